"""The CLI never shows a traceback: every bad argument, file, output or stdout gives one line and exit 2.

Each case of issue 7 §2 has a test here; the mechanism under test is one: argparse types that
refuse bad values before any work (``fs_lap_env.cli.common``), config and record loaders that
raise ``InputError`` (``fs_lap_env.rl.training``, ``fs_lap_env.cli.agents``) and the one handler
in ``fs_lap_env.cli.main.main`` that turns ``InputError``/``OSError``/a closed stdout into one line.
"""

from __future__ import annotations

import copy
import inspect
import json
import os
import subprocess
import sys
import types
import zipfile
from pathlib import Path

import pytest
import yaml

from fs_lap_env.cli import main as cli
from fs_lap_env.cli.main import main
from fs_lap_env.errors import InputError
from fs_lap_env.rl.training import PPO_SETTINGS, env_setting_names, load_agent_config, train

ROOT = Path(__file__).resolve().parents[1]
AGENT = ROOT / "agents" / "fb2020_ojaswat2020"
CONFIG = ROOT / "agents" / "ppo_fb2020_ojaswat2020.yml"
SRC = str(ROOT / "src")


def run_cli(capsys, argv: list[str]) -> tuple[int, str, str]:
    status = main(argv)
    out, err = capsys.readouterr()
    return status, out, err


def assert_one_line_error(status: int, err: str, *fragments: str) -> None:
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "error" in lines[0] and "Traceback" not in err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


def _unwritable_folders(tmp_path: Path) -> list[Path]:
    """Folders no file can be created in: a read-only one (not for root) and /sys."""
    found = []
    if os.geteuid() != 0:
        ro = tmp_path / "read_only"
        ro.mkdir()
        ro.chmod(0o500)
        found.append(ro)
    try:
        Path("/sys/fs-lap-probe").touch()
    except OSError:
        found.append(Path("/sys"))
    return found


# ---------------------------------------------------------------- output files

def test_plot_with_an_unknown_extension(capsys):
    status, out, err = run_cli(capsys, ["qss", "--plot", "x.txt"])
    assert_one_line_error(status, err, "x.txt", ".txt", ".png")
    assert out == ""


@pytest.mark.parametrize("option", ["--plot", "--json", "--csv"])
def test_output_under_a_regular_file(tmp_path, capsys, option):
    regular = tmp_path / "afile"
    regular.write_text("x")
    suffix = {"--plot": ".png", "--json": ".json", "--csv": ".csv"}[option]
    argv = ["compare", "--agent", "cautious", option, str(regular / f"out{suffix}")]
    status, out, err = run_cli(capsys, argv)
    assert_one_line_error(status, err, "is a file, not a folder")
    assert out == ""  # refused before the lap is driven


@pytest.mark.parametrize("option", ["--plot", "--json", "--csv"])
def test_output_into_an_unwritable_folder(tmp_path, capsys, option):
    folders = _unwritable_folders(tmp_path)
    if not folders:
        pytest.skip("no unwritable folder on this machine")
    suffix = {"--plot": ".png", "--json": ".json", "--csv": ".csv"}[option]
    for folder in folders:
        argv = ["compare", "--agent", "cautious", option, str(folder / f"o{suffix}")]
        status, _, err = run_cli(capsys, argv)
        assert_one_line_error(status, err, "cannot write in")


def test_qss_plot_into_an_unwritable_folder(tmp_path, capsys):
    for folder in _unwritable_folders(tmp_path):
        status, _, err = run_cli(capsys, ["qss", "--plot", str(folder / "speed.png")])
        assert_one_line_error(status, err, "cannot write in")


def test_qss_plot_into_a_full_device_does_not_claim_success(tmp_path, capsys):
    # /dev/full itself has no figure extension (refused as such); a .png name for it must fail on write.
    status, out, err = run_cli(capsys, ["qss", "--track", "skidpad", "--plot", "/dev/full"])
    assert_one_line_error(status, err, "unknown file type")
    full = tmp_path / "full.png"
    full.symlink_to("/dev/full")
    status, out, err = run_cli(capsys, ["qss", "--track", "skidpad", "--plot", str(full)])
    assert_one_line_error(status, err, "full.png", "No space left on device")
    assert "plot written" not in out


@pytest.mark.parametrize("option, name", [("--json", "full.json"), ("--csv", "full.csv"),
                                          ("--plot", "full.png")])
def test_compare_outputs_into_a_full_device(tmp_path, capsys, option, name):
    (tmp_path / name).symlink_to("/dev/full")
    status, out, err = run_cli(capsys, ["compare", "--agent", "cautious", "--track", "skidpad", option,
                                        str(tmp_path / name)])
    assert_one_line_error(status, err, name, "No space left on device")
    assert "plot written" not in out


def test_outputs_are_written_when_all_is_well(tmp_path, capsys):
    png = tmp_path / "new" / "folder" / "speed.svg"  # missing folders are created
    status, out, err = run_cli(capsys, ["qss", "--track", "skidpad", "--plot", str(png), "--json"])
    assert status == 0, err
    assert json.loads(out)["plot"] == str(png) and png.read_text().lstrip().startswith("<?xml")


# ---------------------------------------------------------------- stdout closed or full (real processes)

def _fs_lap(args: list[str], **kwargs) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "fs_lap_env.cli.main", *args], env=env, check=False,
                          stderr=subprocess.PIPE, text=True, timeout=120, **kwargs)


def test_stdout_full():
    with open("/dev/full", "w") as full:
        proc = _fs_lap(["tracks"], stdout=full)
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0, proc.stderr
    assert "stdout" in proc.stderr and "Traceback" not in proc.stderr


def test_stdout_a_pipe_closed_by_its_reader():
    read_end, write_end = os.pipe()
    os.close(read_end)  # like `fs-lap tracks | head -c1` once head has gone
    try:
        proc = _fs_lap(["tracks"], stdout=write_end)
    finally:
        os.close(write_end)
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0, proc.stderr
    assert "broken pipe" in proc.stderr and "Traceback" not in proc.stderr


def test_stdout_closed():
    proc = _fs_lap(["vehicles"], stdout=subprocess.DEVNULL, preexec_fn=lambda: os.close(1))
    assert proc.returncode == 2 and "stdout is closed" in proc.stderr and "Traceback" not in proc.stderr


def test_stdout_fine_exit_zero():
    proc = _fs_lap(["tracks", "--json"], stdout=subprocess.PIPE)
    assert proc.returncode == 0 and proc.stderr == "" and {"fb2020_endurance", "skidpad"} <= {
        t["name"] for t in json.loads(proc.stdout)}


# ---------------------------------------------------------------- evaluate: models and records

def _agent_copy(tmp_path: Path, name: str) -> Path:
    folder = tmp_path / name
    folder.mkdir()
    (folder / "model.zip").write_bytes((AGENT / "model.zip").read_bytes())
    (folder / "record.json").write_text((AGENT / "record.json").read_text())
    return folder


@pytest.mark.parametrize("damage, fragment", [
    ("truncated", "not a saved model"),
    ("foreign zip", "cannot load as an SB3 PPO model"),
])
def test_evaluate_a_corrupt_model(tmp_path, capsys, damage, fragment):
    folder = _agent_copy(tmp_path, "agent")
    model = folder / "model.zip"
    if damage == "truncated":
        model.write_bytes(model.read_bytes()[:3000])
    else:
        with zipfile.ZipFile(model, "w") as zf:
            zf.writestr("data", "{not json")
    status, _, err = run_cli(capsys, ["evaluate", "--agent", str(folder)])
    assert_one_line_error(status, err, "model.zip", fragment)


def test_evaluate_a_bare_corrupt_model_zip(tmp_path, capsys):
    bad = tmp_path / "model.zip"
    bad.write_text("garbage")
    status, _, err = run_cli(capsys, ["evaluate", "--agent", str(bad), "--config", str(CONFIG)])
    assert_one_line_error(status, err, "not a saved model")


def _record(**change) -> dict:
    record = json.loads((AGENT / "record.json").read_text())
    record["eval_env_kwargs"].update(change)
    return record


@pytest.mark.parametrize("text, fragment", [
    ('{"eval_env_kwargs": {', "not valid JSON"),
    ("[1, 2]", "expected a JSON object"),
    ('{"seed": 0}', "no 'eval_env_kwargs'"),
    (json.dumps({"eval_env_kwargs": "fb2020"}), "expected a mapping of env settings, got 'fb2020'"),
    (json.dumps(_record(overspeeed="penalty")), "unknown env setting 'overspeeed'"),
    (json.dumps(_record(dt_s="0.05")), "'dt_s'"),
    (json.dumps(_record(laps=True)), "'laps'"),
    (json.dumps(_record(action_gain=50.0)), "action_gain"),
])
def test_evaluate_a_broken_or_incomplete_record(tmp_path, capsys, text, fragment):
    folder = _agent_copy(tmp_path, "agent")
    (folder / "record.json").write_text(text)
    status, _, err = run_cli(capsys, ["evaluate", "--agent", str(folder)])
    assert_one_line_error(status, err, "record.json", fragment)


def test_unknown_env_kwargs_name_the_allowed_ones(tmp_path, capsys):
    folder = _agent_copy(tmp_path, "agent")
    (folder / "record.json").write_text(json.dumps(_record(overspeeed="penalty")))
    status, _, err = run_cli(capsys, ["compare", "--agent", str(folder)])
    assert_one_line_error(status, err, "allowed: ", *env_setting_names())


def test_evaluate_json_exits_as_text_mode_on_an_unfinished_lap(capsys):
    argv = ["evaluate", "--agent", "random", "--track", "skidpad"]
    text_status, out, _ = run_cli(capsys, argv)
    json_status, out_json, _ = run_cli(capsys, argv + ["--json"])
    result = json.loads(out_json)
    assert not result["finished"] and result["lap_time_s"] is None
    assert text_status == json_status == 1
    status, out, _ = run_cli(capsys, ["evaluate", "--agent", "cautious", "--track", "skidpad", "--json"])
    assert status == 0 and json.loads(out)["finished"]


# ---------------------------------------------------------------- agent configs

def _config(tmp_path: Path, change) -> Path:
    raw = yaml.safe_load(CONFIG.read_text())
    raw = copy.deepcopy(raw)
    change(raw)
    path = tmp_path / "agent.yml"
    path.write_text(yaml.safe_dump(raw))
    return path


def _env(**kw):
    return lambda raw: raw["fs_lap_env"]["env_kwargs"].update(kw)


def _ppo(**kw):
    return lambda raw: raw["FSLap-v0"].update(kw)


BAD_CONFIGS = {
    "misspelt overspeed": (_env(overspeeed="penalty"),
                           ["unknown env setting 'overspeeed'", "allowed: ", "overspeed"]),
    "dt_s as text": (_env(dt_s="0.05"), ["'dt_s'", "'0.05'"]),
    "dt_s out of range": (_env(dt_s=5.0), ["dt_s", "≤ 0.2 s"]),
    "laps as a boolean": (_env(laps=True), ["'laps'", "not a bool"]),
    "env_kwargs not a mapping": (lambda raw: raw["fs_lap_env"].update(env_kwargs=[1, 2]), ["env_kwargs"]),
    "bad eval_kwargs": (lambda raw: raw["fs_lap_env"].update(eval_kwargs={"overspeed": "sideways"}),
                        ["eval_kwargs", "overspeed"]),
    "unknown eval key": (lambda raw: raw["fs_lap_env"].update(eval_kwargs={"stall": 0.0}),
                         ["eval_kwargs", "unknown env setting 'stall'"]),
    "n_envs: abc": (_ppo(n_envs="abc"), ["'n_envs'", "'abc'"]),
    "n_envs zero": (_ppo(n_envs=0), ["'n_envs'"]),
    "n_timesteps as text": (_ppo(n_timesteps="2e6"), ["'n_timesteps'", "!!float"]),
    "learning_rate as text": (_ppo(learning_rate="6e-4"), ["'learning_rate'", "!!float 6e-4"]),
    "learning_rate lin_ not a number": (_ppo(learning_rate="lin_fast"), ["'learning_rate'", "lin_RATE"]),
    "learning_rate lin_ above 1": (_ppo(learning_rate="lin_2"), ["'learning_rate'", "rate ≤ 1"]),
    "gamma above 1": (_ppo(gamma=1.5), ["'gamma'"]),
    "batch_size 1": (_ppo(batch_size=1), ["'batch_size'"]),
    "batch_size above the rollout": (_ppo(batch_size=10**6), ["'batch_size'", "rollout"]),
    "n_steps as a float": (_ppo(n_steps=256.5), ["'n_steps'"]),
    "normalize_advantage as a number": (_ppo(normalize_advantage=1), ["'normalize_advantage'"]),
    "unknown PPO key": (_ppo(learning_rat=0.1), ["unknown key", "'learning_rat'", "learning_rate"]),
    "PPO key fs-lap sets itself": (_ppo(device="cuda"), ["unknown key", "'device'"]),
    "policy CnnPolicy": (_ppo(policy="CnnPolicy"), ["'policy'", "MlpPolicy"]),
    "policy not a name": (_ppo(policy=3), ["'policy'"]),
    "policy_kwargs unknown key": (_ppo(policy_kwargs="dict(net_arch=[64], bogus=1)"),
                                  ["policy_kwargs", "'bogus'"]),
    "policy_kwargs bad net_arch": (_ppo(policy_kwargs="dict(net_arch='wide')"), ["net_arch"]),
    "policy_kwargs unparsable": (_ppo(policy_kwargs="dict(("), ["policy_kwargs", "cannot parse"]),
    "seed negative": (lambda raw: raw["fs_lap_env"].update(seed=-1), ["'seed'"]),
    "eval_freq as text": (lambda raw: raw["fs_lap_env"].update(eval_freq="often"), ["'eval_freq'"]),
    "two env sections": (lambda raw: raw.update({"Other-v0": {}}), ["exactly one env-id"]),
    "foreign env id": (lambda raw: raw.update({"CartPole-v1": raw.pop("FSLap-v0")}),
                       ["'CartPole-v1'", "FSLap-v0"]),
    "section not a mapping": (lambda raw: raw.update({"FSLap-v0": [1]}), ["expected a mapping"]),
}


@pytest.mark.parametrize("case", list(BAD_CONFIGS))
def test_bad_config_is_refused_when_it_loads(tmp_path, case):
    change, fragments = BAD_CONFIGS[case]
    with pytest.raises(InputError) as info:
        load_agent_config(_config(tmp_path, change))
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(tmp_path))
    for fragment in fragments:
        assert fragment in message, (fragment, message)


def test_linear_learning_rate_is_sb3s_linear_schedule(tmp_path):
    """RL Zoo's ``lin_RATE``: RATE at the start of learn(), falling linearly to 0 at its end."""
    from fs_lap_env.rl.training import ppo_arguments

    cfg = load_agent_config(_config(tmp_path, _ppo(learning_rate="lin_3e-4")))
    assert cfg.ppo_kwargs["learning_rate"] == "lin_3e-4"  # the config keeps the text (records)
    rate = ppo_arguments(cfg.ppo_kwargs)["learning_rate"]
    assert [rate(p) for p in (1.0, 0.5, 0.0)] == pytest.approx([3e-4, 1.5e-4, 0.0])
    assert ppo_arguments({"learning_rate": 1e-3})["learning_rate"] == 1e-3


@pytest.mark.parametrize("case", ["misspelt overspeed", "dt_s as text", "n_envs: abc", "gamma above 1",
                                  "policy CnnPolicy"])
def test_bad_config_through_the_cli(tmp_path, capsys, case):
    change, fragments = BAD_CONFIGS[case]
    path = _config(tmp_path, change)
    status, _, err = run_cli(capsys, ["train", "--config", str(path), "--run-dir", str(tmp_path / "run")])
    assert_one_line_error(status, err, *fragments)
    assert not (tmp_path / "run").exists()  # nothing was started
    status, _, err = run_cli(capsys, ["evaluate", "--agent", "cautious", "--config", str(path)])
    assert_one_line_error(status, err, *fragments)


@pytest.mark.parametrize("text, fragment", [("FSLap-v0: [\n", "not valid YAML"),
                                            ("- 1\n", "expected a mapping")])
def test_config_that_is_not_a_config(tmp_path, capsys, text, fragment):
    path = tmp_path / "x.yml"
    path.write_text(text)
    status, _, err = run_cli(capsys, ["train", "--config", str(path), "--run-dir", str(tmp_path / "run")])
    assert_one_line_error(status, err, fragment)


def test_shipped_configs_load():
    for path in sorted((ROOT / "agents").glob("*.yml")):
        cfg = load_agent_config(path)
        assert cfg.n_envs >= 1 and cfg.n_timesteps >= 1
        if cfg.env_id == "FSEndurance-v0":  # the endurance always starts from rest on the line
            assert "random_start" not in cfg.eval_env_kwargs
        else:
            assert cfg.eval_env_kwargs["random_start"] is False


def test_ppo_settings_are_parameters_of_sb3_ppo():
    from stable_baselines3 import PPO

    params = set(inspect.signature(PPO.__init__).parameters)
    assert set(PPO_SETTINGS) <= params
    # Every key SB3 takes that a config may set is checked; the rest fs-lap sets itself or are classes.
    set_by_fs_lap = {"self", "policy", "env", "seed", "device", "verbose", "tensorboard_log",
                     "_init_setup_model", "rollout_buffer_class", "rollout_buffer_kwargs"}
    assert params - set_by_fs_lap == set(PPO_SETTINGS)


def test_config_env_settings_are_the_env_config_fields():
    from fs_lap_env.envs.lap import FSLapEnv

    env = FSLapEnv(**load_agent_config(CONFIG).eval_env_kwargs)
    assert set(env_setting_names()) >= {"track", "vehicle", "dt_s", "overspeed", "action_gain"}
    assert env.engine.config.action_gain == 2.0


# ---------------------------------------------------------------- train arguments

@pytest.mark.parametrize("steps", ["-5", "nan", "0", "1.5", "inf", "lots"])
def test_train_steps_must_be_a_whole_number(tmp_path, capsys, steps):
    status, _, err = run_cli(capsys, ["train", "--config", str(CONFIG), "--run-dir", str(tmp_path / "r"),
                                      "--steps", steps])
    assert_one_line_error(status, err, "--steps", "whole number")


def test_train_seed_must_be_a_whole_number(tmp_path, capsys):
    status, _, err = run_cli(capsys, ["train", "--config", str(CONFIG), "--run-dir", str(tmp_path / "r"),
                                      "--seed", "-1"])
    assert_one_line_error(status, err, "--seed")


def test_train_zero_steps_is_refused_not_the_full_count(tmp_path):
    cfg = load_agent_config(CONFIG)
    with pytest.raises(InputError, match="total steps"):
        train(cfg, tmp_path / "r", total_steps=0, progress_bar=False)
    assert not (tmp_path / "r").exists()


def test_train_run_dir_not_writable(tmp_path, capsys):
    regular = tmp_path / "afile"
    regular.write_text("x")
    cases = [(regular, "is a file, not a folder"), (regular / "run", "is a file, not a folder")]
    cases += [(folder / "run", "cannot write in") for folder in _unwritable_folders(tmp_path)]
    for run_dir, fragment in cases:
        for option in ("--run-dir", "--ship"):
            argv = ["train", "--config", str(CONFIG), "--run-dir", str(tmp_path / "ok"), option, str(run_dir)]
            status, _, err = run_cli(capsys, argv)
            assert_one_line_error(status, err, option, fragment)
    assert not (tmp_path / "ok").exists()


@pytest.mark.parametrize("value", ["nan", "inf", "-1", "0.5", "x"])
def test_brake_threshold_out_of_range(capsys, value):
    status, _, err = run_cli(capsys, ["compare", "--agent", "cautious", "--brake-threshold", value])
    assert_one_line_error(status, err, "--brake-threshold")


@pytest.mark.parametrize("command", [["qss"], ["energy"]])
@pytest.mark.parametrize("value", ["1e-9", "1000", "nan", "0"])
def test_resolution_out_of_range(capsys, command, value):
    """Issue 7 §1.7: ``--resolution 1e-9`` (once a MemoryError) and ``--resolution 1000`` (once a 105 s
    lap for a 68 s one) are refused before any solve, with the allowed range."""
    status, _, err = run_cli(capsys, [*command, "--resolution", value])
    assert_one_line_error(status, err, "--resolution")


def test_resolution_bounds_are_the_solvers():
    """The CLI's ``--resolution`` range is the QSS solver's own (``qss_grid``)."""
    from fs_lap_env.solvers.qss_grid import MAX_RESOLUTION_M, MIN_RESOLUTION_M

    parser = cli.build_parser()
    for command in (["qss"], ["energy", "--budget-kj", "500"]):
        for ok in (MIN_RESOLUTION_M, MAX_RESOLUTION_M):
            assert parser.parse_args([*command, "--resolution", repr(ok)]).resolution == ok
        for bad in (MIN_RESOLUTION_M * 0.999, MAX_RESOLUTION_M * 1.001):
            with pytest.raises(SystemExit):
                parser.parse_args([*command, "--resolution", repr(bad)])


def test_ship_from_a_run_that_is_not_there(tmp_path, capsys):
    status, _, err = run_cli(capsys, ["ship", "--run-dir", str(tmp_path / "nope"), "--config", str(CONFIG),
                                      "--to", str(tmp_path / "dest")])
    assert_one_line_error(status, err, "no such run folder")


# ---------------------------------------------------------------- the registry: one handler for every command

def test_a_registered_command_gets_the_central_error_handling(monkeypatch, capsys):
    calls = []

    def boom(args):
        raise InputError(f"demo: field 'laps': {args.laps} is not allowed\n(second line)")

    def oserror(args):
        raise PermissionError(13, "Permission denied", "/root/secret.csv")

    def generate(args):
        calls.append(args.seed)
        print("generated")
        return 0

    def add_parser(commands):
        demo = commands.add_parser("demo", handler=boom, help="a demo command")
        demo.add_argument("--laps", type=int, default=3)
        commands.add_parser("demo-os", handler=oserror)
        gen = commands.subcommands("tracks").add_parser("demo-generate", handler=generate)
        gen.add_argument("--seed", type=int, default=0)

    module = types.ModuleType("fs_lap_env_demo_commands")
    module.add_parser = add_parser
    monkeypatch.setitem(sys.modules, module.__name__, module)
    monkeypatch.setattr(cli, "COMMAND_MODULES", cli.COMMAND_MODULES + (module.__name__,))

    status, _, err = run_cli(capsys, ["demo", "--laps", "7"])
    assert_one_line_error(status, err, "demo: field 'laps': 7 is not allowed")
    status, _, err = run_cli(capsys, ["demo-os"])
    assert_one_line_error(status, err, "/root/secret.csv", "Permission denied")
    status, out, _ = run_cli(capsys, ["tracks", "demo-generate", "--seed", "5"])
    assert status == 0 and out == "generated\n" and calls == [5]
    status, out, _ = run_cli(capsys, ["tracks"])  # the parent command keeps its own handler
    assert status == 0 and "fb2020_endurance" in out
    status, _, err = run_cli(capsys, ["tracks", "nope"])
    assert_one_line_error(status, err, "nope")


def test_a_bug_is_one_line_unless_asked_for_the_traceback(monkeypatch, capsys):
    def add_parser(commands):
        commands.add_parser("bug", handler=lambda args: 1 / 0)

    module = types.ModuleType("fs_lap_env_bug_commands")
    module.add_parser = add_parser
    monkeypatch.setitem(sys.modules, module.__name__, module)
    monkeypatch.setattr(cli, "COMMAND_MODULES", cli.COMMAND_MODULES + (module.__name__,))
    monkeypatch.delenv("FS_LAP_TRACEBACK", raising=False)
    status, _, err = run_cli(capsys, ["bug"])
    assert status == 3 and err.count("\n") == 1 and "ZeroDivisionError" in err and "FS_LAP_TRACEBACK" in err
    monkeypatch.setenv("FS_LAP_TRACEBACK", "1")
    with pytest.raises(ZeroDivisionError):
        main(["bug"])


def test_usage_errors_and_help(capsys):
    status, _, err = run_cli(capsys, ["qss", "--resolution", "nan"])
    assert_one_line_error(status, err, "--resolution")
    status, _, err = run_cli(capsys, ["no-such-command"])
    assert_one_line_error(status, err, "no-such-command")
    status, out, _ = run_cli(capsys, ["--help"])
    assert status == 0 and "qss" in out and "evaluate" in out


def test_env_settings_check_works_with_a_pydantic_config_class(monkeypatch):
    """The engine's LapConfig becomes a strict pydantic model: the same one-line errors come out."""
    import pydantic

    from fs_lap_env.rl import config as rl_config
    from fs_lap_env.rl import training

    class StrictConfig(pydantic.BaseModel):
        model_config = pydantic.ConfigDict(extra="forbid", strict=True, frozen=True)
        dt_s: float = pydantic.Field(0.05, gt=0, le=1.0)
        laps: int = 1

        @pydantic.field_validator("laps")
        @classmethod
        def _laps(cls, value: int) -> int:
            if value > 100:
                raise InputError(f"FSLap argument 'laps': {value} is not allowed (1…100)")
            return value

    monkeypatch.setattr(rl_config, "_config_class_of", lambda env_id: StrictConfig)
    assert training.env_setting_names() == ["dt_s", "laps"]
    assert training.validate_env_kwargs({"dt_s": 0.1, "laps": 2}, "cfg") == {"dt_s": 0.1, "laps": 2}
    for kwargs, fragments in [({"dt_s": "0.05"}, ["cfg", "dt_s"]), ({"dt_s": 5.0}, ["cfg", "dt_s"]),
                              ({"laps": True}, ["cfg", "laps"]), ({"laps": 500}, ["cfg", "laps"]),
                              ({"overspeeed": "penalty"},
                               ["unknown env setting 'overspeeed'", "dt_s, laps"])]:
        with pytest.raises(InputError) as info:
            training.validate_env_kwargs(kwargs, "cfg")
        message = str(info.value)
        assert "\n" not in message and message.startswith("cfg")
        assert all(f in message for f in fragments), message
