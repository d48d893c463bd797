"""Seeds and hyperparameter sweeps as Ray Tune trials: one trial per (configuration, seed).

Each trial runs the ordinary :func:`fs_lap_env.rl.training.train` (same env, same records, one
torch thread) into its own run folder, so a sweep folder is a set of ordinary run folders plus a
manifest::

    RUN_DIR/sweep.json                      what was asked for: base config, seeds, grid, trials
    RUN_DIR/configs/config_K.yml            configuration K: the base config with its --set values
    RUN_DIR/trials/configK_seedS/           a run folder (checkpoints/, eval.csv, record.json,
                                            best_model.zip, final_model.zip, learning_curve.png,
                                            trial.json: which attempt started from which step)
    RUN_DIR/ray/tune/                       Ray Tune's own experiment state (for Tuner.restore)
    RUN_DIR/summary.json, learning_curves.png   the summary across seeds

Ray is an optional dependency (``pip install -e .[ray]``) and is imported only inside the
functions that start trials; the grid, the manifest and the summary work without it.

Resume: a trial whose folder holds a finished ``record.json`` is kept as it is; one with
checkpoints continues from the newest (``train(resume=True)``); one without starts afresh.
``run_sweep(..., resume=True)`` restores Ray Tune's experiment (``Tuner.restore``, which keeps the
finished trials' results) when its state is readable, else starts a new Tune experiment over the
same trials; either way the trial folders decide what is left to do.

The summary per configuration across seeds follows the rliable convention used by
``fs-lap benchmark`` (``rl.benchmark.iqm`` / ``stratified_bootstrap_ci``): the interquartile mean
of the evaluation ratio to QSS with a 95 % percentile-bootstrap interval, an evaluation that did
not finish cleanly scoring ``UNFINISHED_RATIO`` (2.0: a lap twice the optimum).
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os
import re
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fs_lap_env.errors import InputError
from fs_lap_env.report.analysis import finite_json
from fs_lap_env.rl.benchmark import iqm, stratified_bootstrap_ci
from fs_lap_env.rl.config import OUR_KEYS, PPO_KEYS, ZOO_KEYS, env_setting_names, load_agent_config
from fs_lap_env.rl.training import read_eval_history

MANIFEST = "sweep.json"
CONFIGS_DIR = "configs"
TRIALS_DIR = "trials"
RAY_DIR = "ray"
EXPERIMENT_NAME = "tune"
TRIAL_STATE = "trial.json"
SUMMARY_JSON = "summary.json"
CURVES_PNG = "learning_curves.png"
#: The score of an evaluation lap that did not finish cleanly (a lap twice the QSS optimum).
UNFINISHED_RATIO = 2.0
#: The most trials one sweep may ask for (a typo guard: 0-99999 is not a seed list).
MAX_TRIALS = 10_000
RAY_MISSING = "fs-lap sweep needs Ray Tune, an optional extra: pip install -e .[ray]"
#: Keys of the ``fs_lap_env`` section a sweep may vary (seeds come from --seeds).
SWEEPABLE_OURS = tuple(k for k in OUR_KEYS if k not in ("seed", "env_kwargs", "eval_kwargs"))


# ---------------------------------------------------------------- parsing --seeds and --set

_SEEDS_HELP = "expected seeds like 0-4, 0,2,5 or 0-2,10 (whole numbers 0…4294967295; ranges low-high)"


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` → [0, 1, 2, 3, 4]; ``"0,2,5"``, ``"3"`` and mixes (``"0-2,10"``) too.

    Duplicates, a range that runs backwards, a negative or too large seed and anything else are a
    one-line ``InputError``."""
    seeds: list[int] = []
    parts = str(text).replace(" ", "").split(",")
    for part in parts:
        m = re.fullmatch(r"([0-9]+)(?:-([0-9]+))?", part)  # ASCII digits: \d takes ٣ as 3
        if not m:
            raise InputError(f"--seeds {text!r}: {_SEEDS_HELP}")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise InputError(f"--seeds {text!r}: range {part} runs backwards (write low-high)")
        if hi >= 2**32:
            raise InputError(f"--seeds {text!r}: seed {hi} is larger than 4294967295")
        if len(seeds) + hi - lo + 1 > MAX_TRIALS:
            raise InputError(f"--seeds {text!r}: more than {MAX_TRIALS} seeds")
        seeds.extend(range(lo, hi + 1))
    dupes = sorted(s for s, n in Counter(seeds).items() if n > 1)
    if dupes:
        raise InputError(f"--seeds {text!r}: seed {dupes[0]} appears twice")
    return seeds


def split_values(text: str) -> list[str]:
    """Split ``v1,v2`` at the commas outside brackets and quotes (``[0,100],[5,9]`` is two values,
    ``"dict(net_arch=[64, 64])"`` one)."""
    out, depth, quote, cur = [], 0, "", []
    for ch in text:
        if quote:
            cur.append(ch)
            if ch == quote:
                quote = ""
            continue
        if ch in "'\"":
            quote = ch
        elif ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur))
    return [v.strip() for v in out]


def parse_value(text: str) -> Any:
    """One ``--set`` value: an integer, a number (``3e-4`` is a number here, unlike in YAML), YAML
    (``true``, ``null``, ``[0, 100]``), else the text itself (a track name); quotes are removed."""
    t = text.strip()
    if len(t) >= 2 and t[0] == t[-1] and t[0] in "'\"":
        return t[1:-1]
    for kind in (int, float):
        try:
            value = kind(t)
        except ValueError:
            continue
        if kind is float and not math.isfinite(value):
            break
        return value
    try:
        return yaml.safe_load(t)
    except yaml.YAMLError:
        return t


@dataclass(frozen=True)
class SweepKey:
    """Where a ``--set`` key lives in the agent config: the env-id section (PPO / RL Zoo keys), the
    ``fs_lap_env`` section, or its ``env_kwargs`` / ``eval_kwargs``."""

    name: str
    place: str  # "section", "ours", "env_kwargs" or "eval_kwargs"
    key: str


def resolve_key(name: str, env_id: str) -> SweepKey:
    """The place of a ``--set`` key; unknown ones are a one-line ``InputError`` naming the allowed."""
    envs = env_setting_names(env_id)
    if name in PPO_KEYS | ZOO_KEYS:
        return SweepKey(name, "section", name)
    if name in SWEEPABLE_OURS:
        return SweepKey(name, "ours", name)
    if name == "seed":
        raise InputError("--set seed: the seeds are --seeds (e.g. --seeds 0-4)")
    for place in ("env_kwargs", "eval_kwargs"):
        if name.startswith(place + "."):
            key = name[len(place) + 1:]
            if key not in envs:
                raise InputError(f"--set {name}: unknown env setting {key!r} (allowed: {', '.join(envs)})")
            return SweepKey(name, place, key)
    if name in envs:  # a bare env setting: the training env's
        return SweepKey(name, "env_kwargs", name)
    allowed = sorted(ZOO_KEYS | PPO_KEYS) + list(SWEEPABLE_OURS) + ["env_kwargs.<setting>",
                                                                     "eval_kwargs.<setting>"]
    raise InputError(f"--set {name}: unknown key (allowed: {', '.join(allowed)}; env settings: "
                     f"{', '.join(envs)})")


def parse_set(items: Sequence[str], env_id: str) -> list[tuple[SweepKey, list[Any]]]:
    """``["learning_rate=1e-4,3e-4", "n_envs=8"]`` → [(key, [1e-4, 3e-4]), (key, [8])]."""
    out: list[tuple[SweepKey, list[Any]]] = []
    seen: dict[tuple[str, str], str] = {}  # (place, key) → the spelling given first
    for item in items:
        name, sep, values = str(item).partition("=")
        name = name.strip()
        if not sep or not name:
            raise InputError(f"--set {item!r}: expected key=value1,value2,... (e.g. learning_rate=1e-4,3e-4)")
        key = resolve_key(name, env_id)
        where = (key.place, key.key)  # action_gain and env_kwargs.action_gain are one setting
        if where in seen:
            also = "" if seen[where] == name else f" (as --set {seen[where]})"
            raise InputError(f"--set {name}: given twice{also} (list all its values in one "
                             f"--set {name}=v1,v2)")
        seen[where] = name
        texts = split_values(values)
        if any(t == "" for t in texts):
            raise InputError(f"--set {item!r}: an empty value (expected {name}=value1,value2,...)")
        parsed = [parse_value(t) for t in texts]
        if len({json.dumps(v, sort_keys=True, default=str) for v in parsed}) != len(parsed):
            raise InputError(f"--set {item!r}: a value appears twice")
        out.append((key, parsed))
    return out


def apply_overrides(raw: dict[str, Any], env_id: str, overrides: dict[SweepKey, Any]) -> dict[str, Any]:
    """A copy of a parsed agent config file with the overrides written in."""
    new = copy.deepcopy(raw)
    section = new.setdefault(env_id, {}) or {}
    new[env_id] = section
    ours = new.setdefault("fs_lap_env", {}) or {}
    new["fs_lap_env"] = ours
    for key, value in overrides.items():
        if key.place == "section":
            section[key.key] = value
        elif key.place == "ours":
            ours[key.key] = value
        else:
            sub = ours.setdefault(key.place, {}) or {}
            ours[key.place] = sub
            sub[key.key] = value
    return new


def override_label(overrides: dict[str, Any]) -> str:
    """``learning_rate=0.0003 n_envs=8`` (``base`` for the config as it is)."""
    if not overrides:
        return "base"
    return " ".join(f"{k}={json.dumps(v) if not isinstance(v, str) else v}" for k, v in overrides.items())


def expand_grid(config_path: str | Path, set_items: Sequence[str]) -> list[dict[str, Any]]:
    """Every configuration of the grid: ``{"overrides": {name: value}, "raw": config dict}``, each
    checked with ``load_agent_config`` (same rules and messages as a config file)."""
    config_path = Path(config_path)
    base = load_agent_config(config_path)  # the file itself first: its own error messages
    raw = base.raw
    env_id = base.env_id
    sets = parse_set(set_items, env_id)
    keys = [k for k, _ in sets]
    grid = []
    for values in itertools.product(*(v for _, v in sets)):
        overrides = dict(zip(keys, values))
        new_raw = apply_overrides(raw, env_id, overrides)
        named = {k.name: v for k, v in overrides.items()}
        with tempfile.TemporaryDirectory() as scratch:
            probe = Path(scratch) / config_path.name
            probe.write_text(yaml.safe_dump(new_raw, sort_keys=False))
            try:
                checked = load_agent_config(probe)
            except InputError as exc:
                message = str(exc).replace(str(probe), "").lstrip(": ")
                raise InputError(f"--set {override_label(named)}: {message}") from None
        grid.append({"overrides": named, "raw": new_raw, "config": checked})
    return grid


def check_trial_kinds(grid: Sequence[dict[str, Any]], config_path: str | Path,
                      benchmark_suite: str | None) -> None:
    """Before any trial starts: every configuration's env, its benchmark and its starting model
    are of one kind. The benchmark suites drive FSLap-v0 laps (an FSEndurance-v0 config is scored
    against its energy-optimal run instead), and an ``init_model`` must fit the config's env (its
    observation and action shapes). A mismatch is one ``InputError`` line."""
    from fs_lap_env.rl.training import is_endurance

    envs: dict[str, tuple[tuple[int, ...], tuple[int, ...]]] = {}
    for point in grid:
        cfg = point["config"]
        where = f"{config_path}" + (f" with --set {override_label(point['overrides'])}"
                                    if point["overrides"] else "")
        if benchmark_suite is not None and is_endurance(cfg.env_id):
            control = cfg.env_kwargs.get("control", "strategy")
            raise InputError(f"--benchmark {benchmark_suite}: the benchmark suites drive FSLap-v0 laps, and "
                             f"{where} trains FSEndurance-v0 ({control} control; its trials are scored "
                             "against the energy-optimal run): leave --benchmark out")
        if cfg.init_model:
            key = json.dumps([cfg.env_id, cfg.env_kwargs], sort_keys=True, default=str)
            if key not in envs:
                envs[key] = _env_shapes(cfg.env_id, cfg.env_kwargs)
            model = _model_shapes(Path(cfg.init_model))
            if model != envs[key]:
                env_obs, env_act = envs[key]
                raise InputError(f"{where}: init_model {cfg.init_model} does not fit this config's "
                                 f"{cfg.env_id.removeprefix('fs_lap_env:')} (model observation / action "
                                 f"shapes {model[0]} / {model[1]}, the env's {env_obs} / {env_act})")


def _env_shapes(env_id: str, env_kwargs: dict[str, Any]) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(observation shape, action shape) of one car of the config's env."""
    from fs_lap_env.rl.training import is_endurance

    if is_endurance(env_id):
        from fs_lap_env.envs.endurance import FSEnduranceEnv as env_class
    else:
        from fs_lap_env.envs.lap import FSLapEnv as env_class
    env = env_class(**env_kwargs)
    return tuple(env.observation_space.shape), tuple(env.action_space.shape)


def _model_shapes(path: Path) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(observation shape, action shape) a saved SB3 model was trained on, read from its ``data``."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data"))
        spaces = [data[name]["_shape"] for name in ("observation_space", "action_space")]
        spaces = [json.loads(sp) if isinstance(sp, str) else sp for sp in spaces]
        return tuple(tuple(int(n) for n in sp) for sp in spaces)  # type: ignore[return-value]
    except (OSError, KeyError, TypeError, ValueError, zipfile.BadZipFile):
        raise InputError(f"init_model {path}: not a saved SB3 model (no observation / action spaces in "
                         "its data)") from None


# ---------------------------------------------------------------- the sweep's folder

def trial_name(config_index: int, seed: int) -> str:
    return f"config{config_index}_seed{seed}"


def prepare_sweep(config_path: str | Path, seeds: Sequence[int], set_items: Sequence[str],
                  run_dir: str | Path, steps: int | None = None,
                  benchmark_suite: str | None = None) -> dict[str, Any]:
    """Check everything, write ``configs/`` and ``sweep.json`` into ``run_dir``; the manifest.

    Nothing is written when any configuration is bad; a folder that already holds a sweep is
    refused (resume it, or choose another)."""
    return write_sweep(plan_sweep(config_path, seeds, set_items, run_dir, steps, benchmark_suite))


def plan_sweep(config_path: str | Path, seeds: Sequence[int], set_items: Sequence[str], run_dir: str | Path,
               steps: int | None = None, benchmark_suite: str | None = None) -> dict[str, Any]:
    """Everything ``prepare_sweep`` checks, nothing written: the plan ``write_sweep`` writes."""
    run_dir = Path(run_dir).resolve()
    if (run_dir / MANIFEST).exists():
        raise InputError(f"{run_dir}: already holds a sweep ({MANIFEST}); --resume continues it, "
                         "or choose another --run-dir")
    if run_dir.is_dir():
        # A trial folder already there (say trials/config0_seed0 of a sweep whose sweep.json was removed)
        # would count as finished without training: a new sweep starts in a new or empty folder.
        others = sorted(p.name for p in run_dir.iterdir() if not p.name.startswith("."))
        if others:
            held = ", ".join(others[:3]) + (", …" if len(others) > 3 else "")
            raise InputError(f"{run_dir}: not a sweep folder and not empty (holds {held}); a new sweep "
                             "needs a new or empty --run-dir")
    if steps is not None and not (isinstance(steps, int) and steps >= 1):
        raise InputError(f"--steps: must be a whole number ≥ 1, got {steps!r}")
    if benchmark_suite is not None:
        from fs_lap_env.rl.benchmark import suite_tracks

        suite_tracks(benchmark_suite)  # an unknown suite: one line, before anything runs
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise InputError("--seeds: no seeds")
    grid = expand_grid(config_path, set_items)
    if len(grid) * len(seeds) > MAX_TRIALS:
        raise InputError(f"the sweep asks for {len(grid) * len(seeds)} trials (at most {MAX_TRIALS})")
    check_trial_kinds(grid, config_path, benchmark_suite)
    configurations = []
    texts = {}
    for k, point in enumerate(grid):
        path = run_dir / CONFIGS_DIR / f"config_{k}.yml"
        header = (f"# fs-lap sweep configuration {k}: {Path(config_path)} with "
                  f"{override_label(point['overrides'])}\n# (the seed of each trial is its own: --seeds)\n")
        texts[str(path)] = header + yaml.safe_dump(point["raw"], sort_keys=False)
        configurations.append({"index": k, "label": override_label(point["overrides"]),
                               "overrides": point["overrides"], "config_file": str(path)})
    trials = [{"name": trial_name(c["index"], s), "config_index": c["index"], "seed": s}
              for c in configurations for s in seeds]
    manifest = {
        "config": str(Path(config_path).resolve()),
        "seeds": seeds,
        "set": list(set_items),
        "steps": steps,
        "benchmark_suite": benchmark_suite,
        "working_dir": os.getcwd(),
        "configurations": configurations,
        "trials": trials,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    return {"run_dir": str(run_dir), "manifest": manifest, "config_texts": texts}


def write_sweep(plan: dict[str, Any]) -> dict[str, Any]:
    """Write a ``plan_sweep`` plan: ``configs/``, ``trials/`` and ``sweep.json``; the manifest."""
    run_dir = Path(plan["run_dir"])
    if (run_dir / MANIFEST).exists():
        raise InputError(f"{run_dir}: already holds a sweep ({MANIFEST}); --resume continues it, "
                         "or choose another --run-dir")
    (run_dir / CONFIGS_DIR).mkdir(parents=True, exist_ok=True)
    (run_dir / TRIALS_DIR).mkdir(parents=True, exist_ok=True)
    for path, text in plan["config_texts"].items():
        Path(path).write_text(text)
    manifest = plan["manifest"]
    (run_dir / MANIFEST).write_text(json.dumps(finite_json(manifest), indent=2))
    return manifest


LOCK = "sweep.lock"


@contextmanager
def sweep_lock(run_dir: str | Path) -> Iterator[None]:
    """Hold ``RUN_DIR/sweep.lock`` while a sweep runs: a second ``fs-lap sweep`` on the same folder
    (a ``--resume`` while it still runs) would train the same trial folders twice at once. An
    advisory ``flock``: the kernel drops it when the process ends, however it ends, so a killed
    sweep leaves no stale lock (on NFS it covers every client; where locks are not supported at
    all there is no check)."""
    import fcntl

    path = Path(run_dir) / LOCK
    with path.open("a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            raise InputError(f"{run_dir}: a sweep is already running in this folder ({holder}); wait for "
                             "it or stop it, then --resume") from None
        except OSError:
            pass  # a file system without locks
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} on {os.uname().nodename}\n")
        fh.flush()
        yield


def read_manifest(run_dir: str | Path) -> dict[str, Any]:
    """The ``sweep.json`` of a sweep folder (one-line ``InputError`` if there is none or it is bad)."""
    path = Path(run_dir) / MANIFEST
    if not path.is_file():
        raise InputError(f"{run_dir}: not a sweep folder (no {MANIFEST})")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise InputError(f"{path}: not valid JSON (a sweep manifest)") from None
    if not isinstance(manifest, dict) or not {"configurations", "trials"} <= set(manifest):
        raise InputError(f"{path}: not a sweep manifest (needs 'configurations' and 'trials')")
    return manifest


def check_resume_matches(manifest: dict[str, Any], config: str | None, seeds: Sequence[int] | None,
                         set_items: Sequence[str] | None, steps: int | None, run_dir: str | Path,
                         benchmark_suite: str | None = None) -> None:
    """On ``--resume`` the sweep is the manifest's; a flag that asks for another one is an error."""
    asked = {
        "--config": (config is not None and str(Path(config).resolve()) != manifest["config"], config),
        "--seeds": (seeds is not None and list(seeds) != manifest["seeds"], seeds),
        "--set": (bool(set_items) and list(set_items) != manifest["set"], set_items),
        "--steps": (steps is not None and steps != manifest.get("steps"), steps),
        "--benchmark": (benchmark_suite is not None and benchmark_suite != manifest.get("benchmark_suite"),
                        benchmark_suite),
    }
    for flag, (differs, value) in asked.items():
        if differs:
            raise InputError(f"--resume: {flag} {value} differs from the sweep in {run_dir} "
                             f"(resume continues the sweep as it was started; start a new one in "
                             f"another --run-dir)")


def check_manifest_kinds(manifest: dict[str, Any], run_dir: str | Path) -> None:
    """On ``--resume``: the benchmark of a sweep already planned fits its configurations' env
    (``check_trial_kinds``; the starting models were checked when it was planned)."""
    from fs_lap_env.rl.training import is_endurance

    suite = manifest.get("benchmark_suite")
    if suite is None:
        return
    for c in manifest["configurations"]:
        raw = yaml.safe_load(Path(config_file(c, run_dir)).read_text()) or {}
        env_ids = [k for k in raw if k != "fs_lap_env"]
        if any(is_endurance(str(k)) for k in env_ids):
            raise InputError(f"--resume: the sweep in {run_dir} benchmarks on {suite}, which drives "
                             f"FSLap-v0 laps, and its configuration {c.get('index', '?')} trains "
                             "FSEndurance-v0: start a new sweep without --benchmark")


def config_file(configuration: dict[str, Any], run_dir: str | Path) -> str:
    """The configuration's file in this sweep folder (``configs/config_K.yml``): the manifest's
    absolute path names the folder where the sweep was created, which may since have moved."""
    return str(Path(run_dir).resolve() / CONFIGS_DIR / Path(configuration["config_file"]).name)


def trial_specs(manifest: dict[str, Any], run_dir: str | Path) -> list[dict[str, Any]]:
    """What each Ray trial needs (plain data: it travels to the workers)."""
    run_dir = Path(run_dir).resolve()
    configs = {c["index"]: c for c in manifest["configurations"]}
    specs = []
    for t in manifest["trials"]:
        cfg_file = config_file(configs[t["config_index"]], run_dir)
        trial_dir = run_dir / TRIALS_DIR / t["name"]
        command = " ".join(["fs-lap", "train", "--config", cfg_file, "--seed", str(t["seed"]),
                            "--run-dir", str(trial_dir)]
                           + (["--steps", str(manifest["steps"])] if manifest.get("steps") else []))
        specs.append({**t, "config_file": cfg_file, "trial_dir": str(trial_dir),
                      "steps": manifest.get("steps"),
                      "working_dir": manifest.get("working_dir"), "command": command,
                      "benchmark_suite": manifest.get("benchmark_suite")})
    return specs


def _read_json(path: Path) -> Any:
    """The JSON in ``path``; None when it is missing or not whole (a kill while writing)."""
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None


def benchmark_file(trial_dir: str | Path, suite: str) -> Path:
    return Path(trial_dir) / f"benchmark_{suite}.json"


def trial_state(trial_dir: str | Path, target_steps: int, benchmark_suite: str | None = None) -> str:
    """``finished`` (a record of a run that reached ``target_steps`` and, with a benchmark suite,
    its benchmark result), ``trained`` (trained, the benchmark still to run), ``checkpointed`` (it
    can resume) or ``new``."""
    from fs_lap_env.rl.training import checkpoint_steps

    trial_dir = Path(trial_dir)
    rec = _read_json(trial_dir / "record.json")
    if isinstance(rec, dict) and int(rec.get("steps", 0)) >= target_steps and not rec.get("interrupted"):
        if benchmark_suite and not isinstance(_read_json(benchmark_file(trial_dir, benchmark_suite)), dict):
            return "trained"
        return "finished"
    return "checkpointed" if checkpoint_steps(trial_dir) else "new"


# ---------------------------------------------------------------- one trial (runs on a Ray worker)

EVAL_DISCARDED = "eval_discarded.csv"
BEST_DISCARDED = "best_model_discarded.zip"


def _readable_zip(path: Path) -> bool:
    """The checkpoint is a whole zip file (a kill while saving leaves a cut one)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            return z.testzip() is None
    except (zipfile.BadZipFile, OSError, EOFError):
        return False


def rewind_trial(trial_dir: str | Path) -> int:
    """Make an interrupted trial folder agree with its newest whole checkpoint; returns its step
    count (0: none, the trial starts afresh).

    Ray stops a trial without a ``KeyboardInterrupt``, so ``train`` saves no checkpoint at the step
    it reached; what the trial did after its newest checkpoint is lost, and resuming from that
    checkpoint repeats it. So: a checkpoint that is not a whole zip (cut by the kill) is renamed
    ``*.zip.corrupt``; the evaluations after the newest whole checkpoint move from ``eval.csv`` to
    ``eval_discarded.csv`` (else they were appended again: 2560, 3072, 2560, 3072, …); a
    ``best_model.zip`` saved in that lost stretch becomes ``best_model_discarded.zip``, and the best
    kept evaluation's checkpoint (the same weights) becomes ``best_model.zip`` when it is there.
    Running it again changes nothing."""
    import csv
    import shutil

    from fs_lap_env.rl.training import EVAL_FIELDS, checkpoint_steps

    trial_dir = Path(trial_dir)
    newest = 0
    for steps in reversed(checkpoint_steps(trial_dir)):
        path = trial_dir / "checkpoints" / f"ppo_{steps}_steps.zip"
        if _readable_zip(path):
            newest = steps
            break
        os.replace(path, path.with_name(path.name + ".corrupt"))
    eval_path = trial_dir / "eval.csv"
    rows = read_eval_history(eval_path)
    if rows and rows[-1]["steps"] > newest:
        with eval_path.open(newline="") as fh:
            raw = list(csv.DictReader(fh))  # the rows as written (read_eval_history checked them)
        kept = [r for r, typed in zip(raw, rows) if typed["steps"] <= newest]
        gone = [r for r, typed in zip(raw, rows) if typed["steps"] > newest]
        discarded = trial_dir / EVAL_DISCARDED
        new_file = not discarded.exists()
        with discarded.open("a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=EVAL_FIELDS, extrasaction="ignore")
            if new_file:
                w.writeheader()
            w.writerows(gone)
        scratch = eval_path.with_name(eval_path.name + ".tmp")
        with scratch.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=EVAL_FIELDS, extrasaction="ignore")
            w.writeheader()
            w.writerows(kept)
        os.replace(scratch, eval_path)

        def best_clean(typed_rows: list[dict[str, Any]]) -> dict[str, Any] | None:
            clean = [r for r in typed_rows if r["finished"] and not r["crashed"]]
            return max(clean, key=lambda r: r["return"]) if clean else None  # the first of equals, as train

        best_all = best_clean(rows)
        best_model = trial_dir / "best_model.zip"
        if best_all is not None and best_all["steps"] > newest and best_model.is_file():
            os.replace(best_model, trial_dir / BEST_DISCARDED)
            best_kept = best_clean([r for r in rows if r["steps"] <= newest])
            if best_kept is not None:
                ckpt = trial_dir / "checkpoints" / f"ppo_{int(best_kept['steps'])}_steps.zip"
                if _readable_zip(ckpt):
                    shutil.copyfile(ckpt, best_model)
    if newest == 0 and (trial_dir / "best_model.zip").is_file():  # a lost attempt's, nothing to resume
        os.replace(trial_dir / "best_model.zip", trial_dir / BEST_DISCARDED)
    return newest


def run_trial(spec: dict[str, Any], report: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """One (configuration, seed): ``train`` into the trial's folder, resuming what is there.

    ``report(metrics)`` receives every evaluation (Ray Tune's ``tune.report`` in a sweep) and the
    final metrics. Returns the final metrics."""
    from fs_lap_env.rl.training import plot_run_learning_curve, train

    if spec.get("working_dir") and Path(spec["working_dir"]).is_dir():
        os.chdir(spec["working_dir"])  # relative paths in the config (init_model, track files)
    cfg = load_agent_config(spec["config_file"])
    cfg.seed = int(spec["seed"])
    trial_dir = Path(spec["trial_dir"])
    trial_dir.mkdir(parents=True, exist_ok=True)
    target = int(spec["steps"] or cfg.n_timesteps)
    state_path = trial_dir / TRIAL_STATE
    state = (json.loads(state_path.read_text()) if state_path.is_file()
             else {"name": spec["name"], "attempts": []})
    suite = spec.get("benchmark_suite")
    status = trial_state(trial_dir, target, suite)
    if status == "trained":  # stopped during its benchmark: only that is left
        benchmark_trial(trial_dir, cfg, suite)
    elif status != "finished":
        resumed_from = rewind_trial(trial_dir)  # what the trial did after its newest checkpoint is lost
        status = "checkpointed" if resumed_from else "new"
        state["attempts"].append({"started": time.strftime("%Y-%m-%dT%H:%M:%S"),
                                  "started_unix_s": time.time(),
                                  "resumed_from_steps": resumed_from,
                                  "host": os.uname().nodename})
        state_path.write_text(json.dumps(state, indent=2))

        def on_evaluation(row: dict[str, Any]) -> None:
            if report is not None:
                report({**_metrics(row), "done": False})

        train(cfg, trial_dir, resume=status == "checkpointed", total_steps=target, progress_bar=False,
              command=spec.get("command"), on_evaluation=on_evaluation)
        try:
            plot_run_learning_curve(trial_dir, trial_dir / "learning_curve.png",
                                    title=f"PPO · {spec['name']}")
        except InputError:
            pass  # no evaluation (a run shorter than one eval period): nothing to plot
        if suite:
            benchmark_trial(trial_dir, cfg, suite)
    rows = read_eval_history(trial_dir / "eval.csv")
    final = {**(_metrics(rows[-1]) if rows else {}), "done": True,
             "best_ratio_to_qss": trial_scores(trial_dir)["best"]}
    if report is not None:
        report(final)
    return final


def _metrics(row: dict[str, Any]) -> dict[str, Any]:
    clean = bool(row["finished"]) and not bool(row["crashed"])
    ratio = float(row["ratio_to_qss"])
    return {"steps": int(row["steps"]), "ratio_to_qss": ratio if clean and math.isfinite(ratio) else None,
            "score": ratio if clean and math.isfinite(ratio) else UNFINISHED_RATIO,
            "finished": clean, "eval_return": float(row["return"])}


def benchmark_trial(trial_dir: Path, cfg: Any, suite: str) -> dict[str, Any]:
    """The trial's best model (else its final one) on a benchmark suite: ``benchmark_SUITE.json``."""
    from stable_baselines3 import PPO

    from fs_lap_env.rl.benchmark import run_benchmark

    model_path = trial_dir / "best_model.zip"
    if not model_path.is_file():
        model_path = trial_dir / "final_model.zip"
    model = PPO.load(model_path, device="cpu")
    result = run_benchmark(lambda env: model, dict(cfg.eval_env_kwargs), trial_dir.name, suite=suite)
    out = benchmark_file(trial_dir, suite)
    scratch = out.with_name(out.name + ".tmp")
    scratch.write_text(json.dumps(finite_json(result), indent=2))
    os.replace(scratch, out)  # whole or absent: a kill while writing leaves no half file
    return result


def _tune_trial(config: dict[str, Any]) -> None:
    """The Ray Tune function trainable: one trial, its evaluations reported to Tune."""
    from ray import tune

    run_trial(config["trial"], report=lambda metrics: tune.report(metrics))


def _trial_dirname(trial: Any) -> str:
    return str(trial.config["trial"]["name"])


# ---------------------------------------------------------------- running the sweep on Ray

def require_ray() -> None:
    """``InputError`` with the install line when Ray Tune is not importable."""
    try:
        import ray  # noqa: F401
        from ray import tune  # noqa: F401
    except ImportError:
        raise InputError(RAY_MISSING) from None


def start_ray(address: str | None = None, num_cpus: int | None = None) -> float:
    """``ray.init`` a local Ray (``num_cpus`` CPUs, default all) or join the cluster at ``address``
    (``auto``: the one ``ray start`` runs on this machine); returns the seconds it took."""
    require_ray()
    import logging

    import ray

    t0 = time.perf_counter()
    if ray.is_initialized():
        return 0.0
    if address and address != "auto":
        _check_reachable(address)
    kwargs: dict[str, Any] = {"include_dashboard": False, "logging_level": logging.WARNING,
                              "log_to_driver": True}
    try:
        if address:
            ray.init(address=address, **kwargs)
        else:
            # Ray runs its workers at nice 15 by default: on a machine that does anything else the trials
            # (the whole point here) would only get the CPU left over. RAY_worker_niceness=15 restores it.
            os.environ.setdefault("RAY_worker_niceness", "0")
            ray.init(num_cpus=num_cpus, **kwargs)
    except ConnectionError as exc:
        raise InputError(f"--address {address}: cannot join a Ray cluster there ({exc}); start one with "
                         "`ray start --head`") from None
    except (ValueError, RuntimeError) as exc:
        where = f"--address {address}" if address else "local Ray"
        raise InputError(f"{where}: Ray did not start ({type(exc).__name__}: {exc})") from None
    return time.perf_counter() - t0


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A ``HOST:PORT`` (or ``ray://HOST:PORT``) that takes no connection is refused at once (Ray
    itself keeps retrying for minutes)."""
    import socket

    hostport = address.split("://", 1)[-1]
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise InputError(f"--address {address}: expected auto or HOST:PORT (e.g. 10.0.0.5:6379)")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise InputError(f"--address {address}: no Ray cluster answers there ({exc.strerror or exc}); "
                         "start one with `ray start --head` on that machine") from None


def run_sweep(run_dir: str | Path, *, address: str | None = None, num_cpus: int | None = None,
              max_concurrent: int | None = None, resume: bool = False, verbose: int = 1,
              cpus_per_trial: float = 1.0) -> dict[str, Any]:
    """Run (or resume) the trials of the sweep prepared in ``run_dir``.

    Returns ``{"trials": {name: state}, "errors": {name: message}, "ray_init_s", "wall_s"}``;
    the trial folders hold the results (``summarise_sweep``)."""
    require_ray()
    from ray import tune

    run_dir = Path(run_dir).resolve()
    manifest = read_manifest(run_dir)
    specs = trial_specs(manifest, run_dir)
    t0 = time.perf_counter()
    os.environ.setdefault("RAY_CHDIR_TO_TRIAL_DIR", "0")  # trials chdir to the sweep's working folder
    ray_init_s = start_ray(address, num_cpus)
    trainable = tune.with_resources(_tune_trial, {"cpu": cpus_per_trial})
    storage = str(run_dir / RAY_DIR)
    experiment = Path(storage) / EXPERIMENT_NAME
    restored = False
    if resume and tune.Tuner.can_restore(str(experiment)):
        try:
            tuner = tune.Tuner.restore(str(experiment), trainable, resume_unfinished=True,
                                       resume_errored=True)
            restored = True
        except Exception:  # noqa: BLE001 - unreadable Tune state: the trial folders still know the work
            restored = False
    if not restored:
        if experiment.exists() and resume:
            import shutil

            shutil.rmtree(experiment)  # state Ray cannot restore: a new experiment over the same trials
        tuner = tune.Tuner(
            trainable,
            param_space={"trial": tune.grid_search(specs)},
            tune_config=tune.TuneConfig(max_concurrent_trials=max_concurrent,
                                        trial_name_creator=_trial_dirname,
                                        trial_dirname_creator=_trial_dirname),
            run_config=tune.RunConfig(name=EXPERIMENT_NAME, storage_path=storage, verbose=verbose,
                                      failure_config=tune.FailureConfig(max_failures=0)),
        )
    grid = tuner.fit()
    errors = {}
    for result in grid:
        if result.error is not None:
            name = result.config["trial"]["name"] if result.config else "?"
            errors[name] = f"{type(result.error).__name__}: {str(result.error).strip().splitlines()[-1]}"
    target = {s["name"]: s for s in specs}
    states = {name: trial_state(spec["trial_dir"], _target_steps(spec), spec.get("benchmark_suite"))
              for name, spec in target.items()}
    return {"trials": states, "errors": errors, "ray_init_s": ray_init_s, "restored": restored,
            "wall_s": time.perf_counter() - t0}


def _target_steps(spec: dict[str, Any]) -> int:
    if spec.get("steps"):
        return int(spec["steps"])
    return int(load_agent_config(spec["config_file"]).n_timesteps)


# ---------------------------------------------------------------- summary across seeds

def trial_scores(trial_dir: str | Path) -> dict[str, Any]:
    """A trial's scores: ``best`` (the best clean evaluation's ratio to QSS: the model ``fs-lap ship``
    ships), ``final`` (the last evaluation's; ``UNFINISHED_RATIO`` if it did not finish cleanly),
    ``finished`` (the last evaluation finished cleanly) and the learning curve (steps, score)."""
    trial_dir = Path(trial_dir)
    rows = read_eval_history(trial_dir / "eval.csv")
    curve = [(int(r["steps"]), _metrics(r)["score"]) for r in rows]
    rec = {}
    if (trial_dir / "record.json").is_file():
        rec = json.loads((trial_dir / "record.json").read_text())
    best_eval = rec.get("best_eval")
    if best_eval is None:
        clean = [r for r in rows if r["finished"] and not r["crashed"]]
        best_eval = max(clean, key=lambda r: r["return"]) if clean else None
    best = float(best_eval["ratio_to_qss"]) if best_eval else UNFINISHED_RATIO
    final = curve[-1][1] if curve else UNFINISHED_RATIO
    finished = bool(rows) and bool(rows[-1]["finished"]) and not bool(rows[-1]["crashed"])
    return {"best": best, "final": final, "finished": finished,
            "steps": int(rec.get("steps", curve[-1][0] if curve else 0)),
            "curve": curve, "wall_time_s": rec.get("wall_time_s")}


def score_statistics(scores: Sequence[float], seed: int = 0) -> dict[str, Any]:
    """IQM and 95 % percentile-bootstrap interval of per-seed scores (runs × one task)."""
    s = np.asarray(scores, dtype=float)
    if s.size == 0:
        return {"iqm": None, "ci95": [None, None]}
    lo, hi = stratified_bootstrap_ci(s[:, None], seed=seed)
    return {"iqm": iqm(s), "ci95": [lo, hi]}


def summarise_sweep(run_dir: str | Path) -> dict[str, Any]:
    """Per configuration across its seeds: IQM and bootstrap CI of the best and the final evaluation
    ratio to QSS, the finish rate, per-seed values; with a benchmark suite the IQM/CI over seed ×
    track (``rl.benchmark.across_runs``) and its finish rate, which then rank the configurations.
    Only finished trials count; ``trials_finished`` says how many."""
    from fs_lap_env.rl.benchmark import across_runs

    run_dir = Path(run_dir).resolve()
    manifest = read_manifest(run_dir)
    specs = trial_specs(manifest, run_dir)
    suite = manifest.get("benchmark_suite")
    out_configs = []
    for c in manifest["configurations"]:
        mine = [s for s in specs if s["config_index"] == c["index"]]
        target = _target_steps(mine[0])
        done = [s for s in mine if trial_state(s["trial_dir"], target, suite) == "finished"]
        per_seed = []
        benchmarks = []
        for s in done:
            sc = trial_scores(s["trial_dir"])
            per_seed.append({"seed": s["seed"], "trial": s["name"], "trial_dir": s["trial_dir"],
                             "best_ratio_to_qss": sc["best"], "final_ratio_to_qss": sc["final"],
                             "final_finished": sc["finished"], "steps": sc["steps"],
                             "wall_time_s": sc["wall_time_s"]})
            if suite:
                benchmarks.append(_read_json(benchmark_file(s["trial_dir"], suite)))  # whole: finished
        best = score_statistics([p["best_ratio_to_qss"] for p in per_seed])
        final = score_statistics([p["final_ratio_to_qss"] for p in per_seed])
        entry: dict[str, Any] = {
            "index": c["index"], "label": c["label"], "overrides": c["overrides"],
            "config_file": config_file(c, run_dir), "trials": len(mine), "trials_finished": len(done),
            "iqm_best_ratio_to_qss": best["iqm"], "ci95_best_ratio_to_qss": best["ci95"],
            "iqm_final_ratio_to_qss": final["iqm"], "ci95_final_ratio_to_qss": final["ci95"],
            "finish_rate": float(np.mean([p["final_finished"] for p in per_seed])) if per_seed else None,
            "seeds": per_seed,
        }
        if benchmarks and len(benchmarks) == len(done):
            agg = across_runs(benchmarks, unfinished_ratio=UNFINISHED_RATIO)
            entry["benchmark"] = {"suite": suite, "iqm_ratio_to_qss": agg["iqm_ratio_to_qss"],
                                  "ci95_ratio_to_qss": agg["iqm_ci95_ratio_to_qss"],
                                  "finish_rate": agg["mean_finish_rate"],
                                  "finish_rate_per_seed": agg["finish_rate_per_run"]}
        out_configs.append(entry)
    ranked = [c for c in out_configs if c["trials_finished"]]
    best_config = None
    if ranked:
        def rank(c: dict[str, Any]) -> float:
            return c["benchmark"]["iqm_ratio_to_qss"] if "benchmark" in c else c["iqm_best_ratio_to_qss"]

        bc = min(ranked, key=rank)
        seed_best = min(bc["seeds"], key=lambda p: p["best_ratio_to_qss"])
        best_config = {"index": bc["index"], "label": bc["label"], "config_file": bc["config_file"],
                       "ranked_by": "benchmark IQM" if "benchmark" in bc else "IQM of the best evaluation",
                       "best_trial": seed_best["trial"], "best_trial_dir": seed_best["trial_dir"],
                       "best_trial_ratio_to_qss": seed_best["best_ratio_to_qss"],
                       "ship_command": f"fs-lap ship --run-dir {seed_best['trial_dir']} "
                                       f"--config {bc['config_file']} --to agents/NAME"}
    return {"run_dir": str(run_dir), "config": manifest["config"], "seeds": manifest["seeds"],
            "set": manifest["set"], "steps": manifest.get("steps"), "benchmark_suite": suite,
            "unfinished_ratio": UNFINISHED_RATIO, "configurations": out_configs, "best": best_config}


def format_summary(summary: dict[str, Any]) -> list[str]:
    """The summary as a text table, one row per configuration, then the best and how to ship it."""
    from fs_lap_env.report.analysis import _table

    def f(x: Any) -> str:
        return "—" if x is None else f"{x:.5f}"

    def ci(pair: Sequence[Any]) -> str:
        return "—" if pair[0] is None else f"[{pair[0]:.5f}, {pair[1]:.5f}]"

    bench = any("benchmark" in c for c in summary["configurations"])
    head = ["config", "seeds", "IQM_best", "CI95_best", "IQM_final", "CI95_final", "finish_rate"]
    if bench:
        head += ["IQM_bench", "CI95_bench", "finish_bench"]
    rows = []
    for c in summary["configurations"]:
        row = [f"{c['index']}: {c['label']}", f"{c['trials_finished']}/{c['trials']}",
               f(c["iqm_best_ratio_to_qss"]), ci(c["ci95_best_ratio_to_qss"]),
               f(c["iqm_final_ratio_to_qss"]), ci(c["ci95_final_ratio_to_qss"]),
               "—" if c["finish_rate"] is None else f"{c['finish_rate']:.2f}"]
        if bench:
            b = c.get("benchmark")
            row += [f(b["iqm_ratio_to_qss"]), ci(b["ci95_ratio_to_qss"]), f"{b['finish_rate']:.3f}"] if b \
                else ["—", "—", "—"]
        rows.append(row)
    lines = _table(head, rows)
    lines.append(f"(ratio to QSS: lower is better, 1 = the optimum; an evaluation lap that did not finish "
                 f"cleanly scores {summary['unfinished_ratio']}; 95 % percentile-bootstrap CI across seeds)")
    b = summary["best"]
    if b:
        lines.append(f"best: configuration {b['index']} ({b['label']}), ranked by {b['ranked_by']}; "
                     f"its best seed {b['best_trial']} (ratio {b['best_trial_ratio_to_qss']:.5f})")
        lines.append(f"ship it: {b['ship_command']}")
    return lines


def plot_sweep_curves(summary: dict[str, Any], out: str | Path) -> Path:
    """Learning curves per configuration: the IQM across seeds of the evaluation score (ratio to QSS,
    unfinished = ``UNFINISHED_RATIO``) against steps, with the band from the lowest to the highest seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    fig, ax = plt.subplots(figsize=(8, 4.8))
    drawn = 0
    for c in summary["configurations"]:
        curves = [trial_scores(p["trial_dir"])["curve"] for p in c["seeds"]]
        curves = [cv for cv in curves if cv]
        if not curves:
            continue
        steps = sorted({s for cv in curves for s, _ in cv})
        grid = np.full((len(curves), len(steps)), np.nan)
        for i, cv in enumerate(curves):
            xs = np.array([s for s, _ in cv], dtype=float)
            ys = np.array([v for _, v in cv], dtype=float)
            inside = (np.array(steps) >= xs[0]) & (np.array(steps) <= xs[-1])
            grid[i, inside] = np.interp(np.array(steps)[inside], xs, ys)
        centre = [iqm(col[~np.isnan(col)]) for col in grid.T]
        low, high = np.nanmin(grid, axis=0), np.nanmax(grid, axis=0)
        line, = ax.plot(steps, centre, label=f"{c['index']}: {c['label']} ({len(curves)} seeds)")
        ax.fill_between(steps, low, high, color=line.get_color(), alpha=0.2)
        drawn += 1
    ax.axhline(1.0, color="k", lw=0.8, ls="--", label="QSS optimum")
    ax.set_xlabel("env steps")
    ax.set_ylabel(f"evaluation ratio to QSS (unfinished = {UNFINISHED_RATIO:g})")
    ax.set_title("sweep learning curves: IQM across seeds, band = min…max seed")
    if drawn:
        ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
