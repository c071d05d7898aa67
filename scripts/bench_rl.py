"""Off-policy training throughput, stable-baselines3 against sbx (its JAX port), side by side in one run.

    python scripts/bench_rl.py [--update-steps 20000] [--rounds 2] [--ppo-steps 20480] [--cpu 1]
                               [--out results/bench_rl.json]

SAC (stable-baselines3 and sbx) and TQC (sb3-contrib and sbx) are trained with the committed
SAC settings (``baselines/rl/hyperparams/sac.yml``: the mixed-condition training env, 16
batched scenes, VecNormalize, 256x256 networks, 4 gradient steps per 16 transitions, batch
256, buffer 300k, 10k random steps first; evaluations and checkpoints off), TQC with its
library's defaults on top (25 quantiles, 2 critics, 2 top quantiles dropped per net). Each
measurement is a fresh process pinned to one CPU (``--cpu``; torch with one thread, JAX
with the one CPU it may run on), so the rates are per core. The implementations alternate
within every round (sb3-sac, sbx-sac, sb3-tqc, sbx-tqc, then PPO), so a busy machine slows
both alike; the load average is recorded before and after each measurement.

Per measurement: the random phase (``learning_starts`` env steps, no updates: env stepping
and buffer writes) and the update phase (``--update-steps`` env steps timed from
``learning_starts + WARM_STEPS`` on, so that JAX's compilation is outside the window), in
env steps and gradient updates per second. PPO (stable-baselines3, ``hyperparams/ppo.yml``)
is timed over ``--ppo-steps`` env steps after one warm-up rollout.

The script also compares the constructors: which hyperparameters of the SB3 classes sbx's
accept, which it lacks or adds, and the policy defaults that differ. Prints a table and
writes JSON atomically.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env.benchmark.files import write_json  # noqa: E402

WARM_STEPS = 1024
"""Env steps of the update phase before its clock starts (JAX compiles the update on its first call)."""
IMPLS: dict[str, tuple[str, str, str]] = {
    # name: (hyperparameter file, module, class)
    "sb3-sac": ("sac", "stable_baselines3", "SAC"),
    "sbx-sac": ("sac", "sbx", "SAC"),
    "sb3-tqc": ("sac", "sb3_contrib", "TQC"),
    "sbx-tqc": ("sac", "sbx", "TQC"),
}
PAIRS = (("sac", "sb3-sac", "sbx-sac"), ("tqc", "sb3-tqc", "sbx-tqc"))
"""(algorithm, SB3 implementation, sbx implementation): the ratio is sbx / SB3."""
POLICIES = {
    "sac": ("stable_baselines3.sac.policies:SACPolicy", "sbx.sac.policies:SACPolicy"),
    "tqc": ("sb3_contrib.tqc.policies:TQCPolicy", "sbx.tqc.policies:TQCPolicy"),
}
ALGOS = {
    "sac": ("stable_baselines3:SAC", "sbx:SAC"),
    "tqc": ("sb3_contrib:TQC", "sbx:TQC"),
}


def _load(target: str) -> Any:
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def _defaults(cls: Any) -> dict[str, str]:
    skip = ("self", "env", "observation_space", "action_space", "lr_schedule")
    return {
        p.name: repr(p.default)
        for p in inspect.signature(cls.__init__).parameters.values()
        if p.name not in skip and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
    }


def _difference(sb3: Any, sbx: Any) -> dict[str, Any]:
    """The arguments only one side takes, and the shared ones whose defaults differ (repr, SB3 first)."""
    a, b = _defaults(sb3), _defaults(sbx)
    shared = sorted(set(a) & set(b))
    differ = {
        n: [a[n], b[n]] for n in shared if a[n] != b[n] and "<" not in a[n] + b[n]
    }  # classes and functions (torch / flax) always differ: not listed
    return {
        "only_sb3": sorted(set(a) - set(b)),
        "only_sbx": sorted(set(b) - set(a)),
        "defaults_differ": differ,
    }


def interface() -> dict[str, Any]:
    """For SAC and TQC: how sbx's algorithm and policy constructors differ from SB3's, and whether sac.yml fits."""
    from baselines.rl.hyperparams import read_hyperparameters

    section = read_hyperparameters("sac")
    used = sorted(k for k in section if k in _defaults(_load(ALGOS["sac"][0])))
    report: dict[str, Any] = {"sac_yml_keys": used}
    for algo in ("sac", "tqc"):
        sb3, sbx = (_load(t) for t in ALGOS[algo])
        pol3, polx = (_load(t) for t in POLICIES[algo])
        report[algo] = {
            "algorithm": _difference(sb3, sbx),
            "policy": _difference(pol3, polx),
            "sac_yml_keys_sbx_lacks": [k for k in used if k not in _defaults(sbx)],
        }
    return report


def _timeline_callback(learning_starts: int) -> Any:
    """An SB3 callback noting (wall time, env steps, gradient updates) at the phase boundaries and the end."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Timeline(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.marks: dict[str, tuple[float, int, int]] = {}

        def _mark(self, name: str) -> None:
            updates = int(getattr(self.model, "_n_updates", 0))
            self.marks[name] = (time.perf_counter(), int(self.model.num_timesteps), updates)

        def _on_training_start(self) -> None:
            self._mark("start")

        def _on_step(self) -> bool:
            steps = self.model.num_timesteps
            if "updates_begin" not in self.marks and steps >= learning_starts:
                self._mark("updates_begin")
            if "timed_begin" not in self.marks and steps >= learning_starts + WARM_STEPS:
                self._mark("timed_begin")
            return True

        def _on_training_end(self) -> None:
            self._mark("end")

    return Timeline()


def _venv(hp: dict[str, Any]) -> Any:
    from stable_baselines3.common.vec_env import VecNormalize

    from baselines.rl.envs import training_vec_env
    from baselines.rl.hyperparams import normalize_kwargs

    return VecNormalize(training_vec_env(hp), **normalize_kwargs(hp))


def measure_off_policy(impl: str, update_steps: int) -> dict[str, Any]:
    """One off-policy measurement in this process: random phase and timed update phase rates."""
    from baselines.rl.hyperparams import algo_kwargs, read_hyperparameters

    file, module, name = IMPLS[impl]
    hp = read_hyperparameters(file, overrides={"eval_freq": 0})
    cls = getattr(importlib.import_module(module), name)
    model = cls(env=_venv(hp), seed=0, device="cpu", verbose=0, **algo_kwargs(hp))
    starts = int(hp["learning_starts"])
    timeline = _timeline_callback(starts)
    model.learn(starts + WARM_STEPS + update_steps, callback=timeline, progress_bar=False)
    model.get_env().close()
    m = timeline.marks
    (t0, s0, _), (t1, s1, _) = m["start"], m["updates_begin"]
    (t2, s2, u2), (t3, s3, u3) = m["timed_begin"], m["end"]
    return {
        "random_phase_steps_per_s": (s1 - s0) / (t1 - t0),
        "env_steps_per_s": (s3 - s2) / (t3 - t2),
        "updates_per_s": (u3 - u2) / (t3 - t2),
        "timed_env_steps": s3 - s2,
        "timed_updates": u3 - u2,
        "timed_seconds": t3 - t2,
    }


def measure_ppo(steps: int) -> dict[str, Any]:
    """PPO (stable-baselines3) env steps/s at the committed settings, after one warm-up rollout."""
    from stable_baselines3 import PPO

    from baselines.rl.hyperparams import algo_kwargs, read_hyperparameters

    hp = read_hyperparameters("ppo", overrides={"eval_freq": 0})
    model = PPO(env=_venv(hp), seed=0, device="cpu", verbose=0, **algo_kwargs(hp))
    rollout = int(hp["n_steps"]) * int(hp["n_envs"])
    model.learn(rollout, reset_num_timesteps=False)
    before, t0 = model.num_timesteps, time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    seconds = time.perf_counter() - t0
    model.get_env().close()
    return {"env_steps_per_s": (model.num_timesteps - before) / seconds, "timed_env_steps": steps}


def child(impl: str, update_steps: int, ppo_steps: int, cpu: int | None) -> None:
    """Measure ``impl`` in this (fresh) process, pinned to ``cpu``; print the result as JSON's last line."""
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    import torch

    torch.set_num_threads(1)
    load = os.getloadavg()
    result = measure_ppo(ppo_steps) if impl == "sb3-ppo" else measure_off_policy(impl, update_steps)
    print(json.dumps({**result, "load_before": load, "load_after": os.getloadavg()}))


def _run_child(impl: str, args: argparse.Namespace) -> dict[str, Any]:
    command = [sys.executable, __file__, "--child", impl, "--update-steps", str(args.update_steps)]
    command += ["--ppo-steps", str(args.ppo_steps)] + ([] if args.cpu is None else ["--cpu", str(args.cpu)])
    began = time.perf_counter()
    proc = subprocess.run(command, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"bench_rl: {impl} failed:\n{proc.stderr[-3000:]}")
    result: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    result["process_seconds"] = time.perf_counter() - began
    print(f"bench_rl: {impl}: {_line(result)}", file=sys.stderr, flush=True)
    return result


def _line(result: dict[str, Any]) -> str:
    text = f"{result['env_steps_per_s']:.0f} env steps/s"
    if "updates_per_s" in result:
        text += f", {result['updates_per_s']:.0f} updates/s, random phase {result['random_phase_steps_per_s']:.0f}/s"
    return text + f" (load {result['load_before'][0]:.2f} -> {result['load_after'][0]:.2f})"


def summarize(rounds: list[dict[str, dict[str, Any]]]) -> dict[str, Any]:
    """Per implementation: median rates over the rounds; per algorithm: the per-round sbx / SB3 ratios."""
    impls = list(rounds[0])
    per_impl = {}
    for impl in impls:
        rows = [r[impl] for r in rounds]
        keys = [k for k in ("env_steps_per_s", "updates_per_s", "random_phase_steps_per_s") if k in rows[0]]
        per_impl[impl] = {k: statistics.median(row[k] for row in rows) for k in keys}
        per_impl[impl]["rounds"] = rows
    ratios = {}
    for algo, sb3, sbx in PAIRS:
        values = [r[sbx]["env_steps_per_s"] / r[sb3]["env_steps_per_s"] for r in rounds]
        ratios[algo] = {"sbx_over_sb3_per_round": values, "sbx_over_sb3": statistics.median(values)}
    return {"implementations": per_impl, "ratios": ratios}


def table(summary: dict[str, Any], load: dict[str, Any]) -> str:
    lines = [
        "| implementation | env steps/s (update phase) | gradient updates/s | random phase env steps/s |",
        "|---|---:|---:|---:|",
    ]
    for impl, row in summary["implementations"].items():
        updates = f"{row['updates_per_s']:.0f}" if "updates_per_s" in row else "-"
        random = f"{row['random_phase_steps_per_s']:.0f}" if "random_phase_steps_per_s" in row else "-"
        lines.append(f"| {impl} | {row['env_steps_per_s']:.0f} | {updates} | {random} |")
    lines.append("")
    for algo, ratio in summary["ratios"].items():
        rounds = ", ".join(f"{v:.2f}" for v in ratio["sbx_over_sb3_per_round"])
        lines.append(f"{algo.upper()}: sbx / SB3 = {ratio['sbx_over_sb3']:.2f} (rounds: {rounds})")
    before, after = load["before"], load["after"]
    lines.append(
        f"load average (1, 5, 15 min) before {before[0]:.2f} {before[1]:.2f} {before[2]:.2f},"
        f" after {after[0]:.2f} {after[1]:.2f} {after[2]:.2f} on {os.cpu_count()} CPUs"
    )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--update-steps", type=int, default=20000, help="timed env steps of the update phase")
    parser.add_argument("--rounds", type=int, default=2, help="rounds; each runs every implementation once")
    parser.add_argument("--ppo-steps", type=int, default=20480, help="timed PPO env steps per round")
    parser.add_argument("--cpu", type=int, default=1, help="the CPU each measurement is pinned to (-1: none)")
    parser.add_argument("--out", type=Path, default=Path("results/bench_rl.json"))
    parser.add_argument("--child", choices=(*IMPLS, "sb3-ppo"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    args.cpu = None if args.cpu is not None and args.cpu < 0 else args.cpu
    if args.child:
        child(args.child, args.update_steps, args.ppo_steps, args.cpu)
        return
    load: dict[str, Any] = {"before": os.getloadavg()}
    began = time.perf_counter()
    rounds = [{impl: _run_child(impl, args) for impl in (*IMPLS, "sb3-ppo")} for _ in range(args.rounds)]
    load["after"] = os.getloadavg()
    summary = summarize(rounds)
    text = table(summary, load)
    print(text)
    result = {
        **summary,
        "interface": interface(),
        "settings": {
            "hyperparameters": "baselines/rl/hyperparams/sac.yml (SAC and TQC), ppo.yml (PPO)",
            "update_steps": args.update_steps,
            "warm_steps": WARM_STEPS,
            "ppo_steps": args.ppo_steps,
            "rounds": args.rounds,
            "pinned_cpu": args.cpu,
        },
        "versions": _versions(),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_avg": load},
        "wall_seconds": time.perf_counter() - began,
        "table": text,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out, result)
    print(f"\n-> {args.out}")


def _versions() -> dict[str, str]:
    from importlib.metadata import version

    return {name: version(name) for name in ("stable_baselines3", "sb3_contrib", "sbx-rl", "jax", "torch")}


if __name__ == "__main__":
    main()
