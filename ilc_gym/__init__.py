"""ilc-gym: a Gymnasium benchmark for tuning PD-P nonlinear iterative learning control."""

from ilc_gym.gains import GAIN_NAMES, PAPER_GAINS, GainSpace, validate_gains
from ilc_gym.model import Planar2LinkModel, convergence_condition, make_model
from ilc_gym.params import TT3000_ESTIMATED, TT3000_STANDARD, ArmParams
from ilc_gym.simulator import ILCResult, ILCSimulator, run_ilc
from ilc_gym.trajectory import DesiredTrajectory, paper_trajectory

__version__ = "0.1.0"

__all__ = [
    "GAIN_NAMES",
    "PAPER_GAINS",
    "TT3000_ESTIMATED",
    "TT3000_STANDARD",
    "ArmParams",
    "DesiredTrajectory",
    "GainSpace",
    "ILCResult",
    "ILCSimulator",
    "Planar2LinkModel",
    "convergence_condition",
    "make_model",
    "paper_trajectory",
    "run_ilc",
    "validate_gains",
]
