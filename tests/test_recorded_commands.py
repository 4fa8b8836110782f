"""Every committed result still answers to the command recorded with it.

For each ``experiments/results/**/command.txt`` the recorded command is parsed by
today's CLI, up to the point where it would start work: a folder with a
``command.json`` must be accepted as a resume of that command (same canonical config,
so the same task), and a sensitivity table must be recomputed on the env it records.
Nothing is computed: the command stops right there.
"""

from __future__ import annotations

import importlib
import json
import shlex
import shutil
from pathlib import Path

import pytest

from agents.study import jobstore, parts
from ilc_gym.cli import COMMANDS

pytest.importorskip("optuna")

RESULTS = Path(__file__).resolve().parents[1] / "experiments" / "results"
RECORDED = sorted(RESULTS.rglob("command.txt"))


class _Stop(BaseException):
    """Raised where the command would start work (not an Exception: no handler eats it)."""


def _argv(command_txt: Path, out: Path) -> tuple[str, list[str]]:
    words = shlex.split(command_txt.read_text())
    assert words[0] == "ilc-gym", command_txt
    sub, argv = words[1], words[2:]
    i = argv.index("--out")
    argv[i + 1] = str(out)
    return sub, argv


def test_there_are_recorded_commands():
    assert len(RECORDED) >= 10


@pytest.mark.parametrize(
    "command_txt", RECORDED, ids=[str(p.parent.relative_to(RESULTS)) for p in RECORDED]
)
def test_a_recorded_command_resumes_its_folder_or_names_its_env(command_txt, tmp_path, monkeypatch):
    folder = command_txt.parent
    out = tmp_path / "out"
    sub, argv = _argv(command_txt, out)
    module = importlib.import_module(COMMANDS[sub][0])
    seen: dict = {}
    if (folder / "command.json").is_file():
        out.mkdir()
        shutil.copy(folder / "command.json", out / "command.json")

        def prepare(out_dir, config, *, overwrite, **kw):
            seen["resumed"] = jobstore.prepare_out(out_dir, config, overwrite=overwrite, **kw)
            raise _Stop

        monkeypatch.setattr(module, "prepare_out", prepare)
        with pytest.raises(_Stop):
            module.main(argv)
        assert seen["resumed"] is True, f"{command_txt}: command.json is another command's"
    elif (folder / "sensitivity.json").is_file():
        recorded = json.loads((folder / "sensitivity.json").read_text())

        def table(env_id, gains, seeds, env_kwargs):
            seen.update(env_id=env_id, env_kwargs=env_kwargs, seeds=len(seeds))
            raise _Stop

        monkeypatch.setattr(module, "sensitivity_table", table)
        with pytest.raises(_Stop):
            module.main(argv)
        # (the first table predates the env_kwargs field: it ran without any)
        want = {"env_kwargs": {}, **{k: v for k, v in recorded.items() if k != "rows"}}
        assert seen == want
    else:
        pytest.fail(f"{folder}: no command.json or sensitivity.json to check the command by")


def test_the_idealized_task_is_named_where_a_result_was_made_on_it():
    # every recorded command on TT3000ILC-v0 says so: the CLI's default is the digital task
    for command_txt in RECORDED:
        manifest = command_txt.parent / "command.json"
        if not manifest.is_file():
            continue
        config = json.loads(manifest.read_text())
        if config.get("command") == "sequential":  # several tasks: it names them
            assert "--tasks" in command_txt.read_text(), command_txt
            continue
        if config.get("command") == "rl-study":  # several tasks, each named in its report
            assert set(config["tasks"]) <= {"digital", "v0", "family"}, command_txt
            continue
        env = config.get("env_id") or config.get("env_kwargs", {}).get("env_id", "TT3000ILC-v0")
        if env == "TT3000ILC-v0":
            assert "--env TT3000ILC-v0" in command_txt.read_text(), command_txt


@pytest.mark.parametrize("name", sorted(parts.PARTS))
def test_each_committed_study_part_is_finished_and_names_its_env(name):
    assert parts.state(name, RESULTS) == "finished"
    for command in parts.PARTS[name].commands:
        # one task (--env), or the sequential study's several (--tasks)
        assert ("--env" in command or "--tasks" in command) and "--preset" not in command, command
