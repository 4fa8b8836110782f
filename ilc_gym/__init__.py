"""ilc-gym: a Gymnasium benchmark for tuning PD-P nonlinear iterative learning control."""

from ilc_gym.common.gains import GAIN_NAMES, PAPER_GAINS, GainSpace, validate_gains
from ilc_gym.physics.model import Planar2LinkModel, convergence_condition, make_model
from ilc_gym.physics.params import TT3000_ESTIMATED, TT3000_STANDARD, ArmParams
from ilc_gym.physics.trajectory import DesiredTrajectory, paper_trajectory
from ilc_gym.sim.digital import DigitalSimulator
from ilc_gym.sim.learning_run import LearningRun
from ilc_gym.sim.run import run_ilc
from ilc_gym.sim.simulator import BatchResult, ILCResult, ILCSimulator, TrialResult

__version__ = "0.2.0"

__all__ = [
    "GAIN_NAMES",
    "PAPER_GAINS",
    "TT3000_ESTIMATED",
    "TT3000_STANDARD",
    "ArmParams",
    "BatchResult",
    "DesiredTrajectory",
    "DigitalSimulator",
    "GainSpace",
    "ILCResult",
    "ILCSimulator",
    "LearningRun",
    "Planar2LinkModel",
    "TrialResult",
    "convergence_condition",
    "make_model",
    "paper_trajectory",
    "run_ilc",
    "validate_gains",
]

# -- the env ids: importing ilc_gym registers them (ilc_gym.envs.registration) --
from ilc_gym.envs.core import DEFAULT_BUDGET as DEFAULT_BUDGET
from ilc_gym.envs.digital_env import DIGITAL_ENV_DEFAULTS as DIGITAL_ENV_DEFAULTS
from ilc_gym.envs.digital_env import TT3000DigitalILCEnv
from ilc_gym.envs.ilc_env import TT3000ILCEnv, gains_to_action
from ilc_gym.envs.registration import DIGITAL_ENV_ID, ENV_ID, ENV_IDS, VERTICAL_ENV_ID
from ilc_gym.envs.splits import test_seeds, validation_seeds
from ilc_gym.envs.vector_env import TT3000ILCVectorEnv

__all__ += [
    "DIGITAL_ENV_ID",
    "ENV_ID",
    "ENV_IDS",
    "VERTICAL_ENV_ID",
    "TT3000DigitalILCEnv",
    "TT3000ILCEnv",
    "TT3000ILCVectorEnv",
    "gains_to_action",
    "test_seeds",
    "validation_seeds",
]
