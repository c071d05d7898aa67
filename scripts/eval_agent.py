"""Evaluate the AIF agent (and the true-state oracle) on protocol trials, batched.

A diagnostic companion of ``toolreach evaluate``: trial layouts come from
``toolreach_env.benchmark.protocol.make_trial`` (so every agent faces identical trials) and
each condition/speed group runs as one batch through the benchmark's episode loop. Reports per
condition and speed: success (tool picked and mean tip-ball distance over the last
``window`` steps < 100 px), pick rate, and for the agent the hand-belief error (median over
trials of the median, over reaching steps, of |belief hand - true hand|, px), the share of
reversed grips (|grip angle| > 90 deg at the grasp) and of successful trials whose discrete
posterior ends at "at ball / grasped". Tune only on base seeds 100+ (``--seed 100``).

    .venv/bin/python scripts/eval_agent.py --conditions static --speeds 0 --n 30
    .venv/bin/python scripts/eval_agent.py --conditions moving_ball --speeds 0 2 4 6 8 \
        --n 10 --oracle --json results/eval_agent.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aif_agent import make_policy  # noqa: E402
from toolreach_env import MAX_EPISODE_STEPS  # noqa: E402
from toolreach_env.benchmark import files  # noqa: E402
from toolreach_env.benchmark.episode import DEFAULT_ENV, make_env_batch, play_episodes  # noqa: E402
from toolreach_env.benchmark.policy import SummarizingPolicy, obs_mode_of  # noqa: E402
from toolreach_env.benchmark.protocol import FINAL_WINDOW, ProtocolConfig, make_trial  # noqa: E402
from toolreach_env.conditions import SUCCESS_DISTANCE  # noqa: E402


def parse_value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    if text in ("True", "False"):
        return text == "True"
    return text


class _Watched:
    """A policy seen from outside: whether it ever returned NaN actions (replaced by 0), and,
    with ``trace_hand``, its hand belief against the observed hand at every step."""

    def __init__(self, policy, n_steps: int, trace_hand: bool) -> None:
        self.policy, self.trace_hand, self.t = policy, trace_hand, 0
        self.obs_mode = obs_mode_of(policy)
        self.nan_seen = False
        self.hand_err: np.ndarray | None = None
        self.n_steps = n_steps

    def reset(self, obs) -> None:
        self.policy.reset(obs)
        self.hand_err = np.full((len(obs["joint_angles"]), self.n_steps), np.nan)

    def act(self, obs):
        act = np.asarray(self.policy.act(obs))
        if not np.all(np.isfinite(act)):
            self.nan_seen = True
            act = np.nan_to_num(act)
        if self.trace_hand:
            hand_b = self.policy.trace()["hand_px"]
            self.hand_err[:, self.t] = np.linalg.norm(hand_b - obs["link_positions"][:, 3], axis=1)
        self.t += 1
        return act


def run_group(policy_factory, specs, condition, n_steps, window, env_kwargs, trace_hand=False):
    """Run ``specs`` as one batch through the benchmark's episode loop; returns per-trial dicts."""
    b = len(specs)
    policy = _Watched(policy_factory(b), n_steps, trace_hand)
    envs = make_env_batch(DEFAULT_ENV, condition, b, policy.obs_mode, env_kwargs)
    tip = np.empty((b, n_steps))
    grasped = np.zeros((b, n_steps), bool)
    grip = np.full((b, n_steps), np.nan)
    for t, info in play_episodes(policy, envs, specs, n_steps, label="eval_agent"):
        tip[:, t] = info["tip_to_ball"]
        grasped[:, t] = info["grasped"]
        grip[:, t] = info["grip_angle"]
    inner = policy.policy
    summaries = inner.episode_summary() if isinstance(inner, SummarizingPolicy) else [None] * b
    envs.close()
    res = []
    for i, s in enumerate(specs):
        picked = bool(grasped[i, -1])
        err = float(tip[i, -window:].mean())
        pick_step = int(np.argmax(grasped[i])) if picked else -1
        r = {
            "index": s.index,
            "speed": s.speed,
            "picked": picked,
            "pick_step": pick_step,
            "error": err,
            "success": picked and err < SUCCESS_DISTANCE,
            "nan": policy.nan_seen,
            "grip_angle": float(grip[i, pick_step]) if picked else None,
        }
        if summaries[i] is not None:
            r["discrete_state"] = summaries[i]["discrete_state"]
        if trace_hand:
            # reaching steps: the whole trial before the grasp and 300 steps after it
            end = n_steps if not picked else min(n_steps, pick_step + 300)
            r["hand_err_median"] = float(np.median(policy.hand_err[i, :end]))
        res.append(r)
    return res


def summarize(paths: list[str]) -> str:
    """Markdown table (condition, speed, n, agent, oracle, ratio, hand error) from JSONs."""
    rows = []
    for p in paths:
        rows += json.loads(Path(p).read_text())["results"]
    lines = [
        "| condition | speed | n | agent success | oracle success | ratio | target |"
        " agent picked | median hand-belief error (px) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: (r["condition"], r["speed"])):
        a, o = r.get("agent_success"), r.get("oracle_success")
        ratio = (a / o) if (a is not None and o) else float("nan")
        target = "" if r["condition"] == "static" else ("0.9" if r["speed"] <= 4 else "0.7")
        lines.append(
            f"| {r['condition']} | {r['speed']} | {r['n']} | {a:.2f} | "
            f"{'' if o is None else f'{o:.2f}'} | {ratio:.2f} | {target} | "
            f"{r.get('agent_picked', float('nan')):.2f} | "
            f"{r.get('hand_err_median', float('nan')):.1f} |"
        )
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.splitlines()[0])
    ap.add_argument(
        "--summarize",
        nargs="+",
        default=None,
        help="print a markdown table of earlier --json outputs and exit",
    )
    ap.add_argument("--conditions", nargs="+", default=["static"])
    ap.add_argument("--speeds", nargs="+", type=int, default=[0])
    ap.add_argument("--n", type=int, default=10, help="trials per condition and speed")
    ap.add_argument("--n-static", type=int, default=None, help="trials for static")
    ap.add_argument("--steps", type=int, default=MAX_EPISODE_STEPS)
    ap.add_argument("--window", type=int, default=FINAL_WINDOW)
    ap.add_argument(
        "--seed",
        type=int,
        default=100,
        help="base seed (default 100: the tuning set; the benchmark seeds 0-9 are for reporting)",
    )
    ap.add_argument("--oracle", action="store_true", help="also run baselines.oracle")
    ap.add_argument("--no-agent", action="store_true")
    ap.add_argument("--opt", nargs="*", default=[], help="AgentConfig overrides key=value")
    ap.add_argument("--env-opt", nargs="*", default=[], help="env kwargs key=value")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if args.summarize:
        print(summarize(args.summarize))
        return
    options = {k: parse_value(v) for k, v in (o.split("=", 1) for o in args.opt)}
    env_kwargs = {k: parse_value(v) for k, v in (o.split("=", 1) for o in args.env_opt)}
    proto = ProtocolConfig.create(env_kwargs=env_kwargs, n_steps=args.steps, seed=args.seed)
    out = {"options": options, "env_kwargs": env_kwargs, "n": args.n, "steps": args.steps, "results": []}
    for cond in args.conditions:
        speeds = [0] if cond == "static" else args.speeds
        for speed in speeds:
            if cond == "static":
                idx = list(range(args.n_static or args.n))
            else:
                idx = [speed + 9 * k for k in range(args.n)]
            specs = [make_trial(proto, cond, i) for i in idx]
            row = {"condition": cond, "speed": speed, "n": len(specs)}
            if not args.no_agent:
                t0 = time.perf_counter()
                res = run_group(
                    lambda b: make_policy(b, env_kwargs, **options),
                    specs,
                    cond,
                    args.steps,
                    args.window,
                    env_kwargs,
                    trace_hand=True,
                )
                row["agent_time_s"] = time.perf_counter() - t0
                row["agent_success"] = float(np.mean([r["success"] for r in res]))
                row["agent_picked"] = float(np.mean([r["picked"] for r in res]))
                row["agent_error_median"] = float(np.median([r["error"] for r in res]))
                row["hand_err_median"] = float(np.median([r["hand_err_median"] for r in res]))
                row["agent_nan"] = any(r["nan"] for r in res)
                grips = [abs(r["grip_angle"]) > 90 for r in res if r["grip_angle"] is not None]
                row["agent_reversed_grips"] = float(np.mean(grips)) if grips else None
                ends = [r.get("discrete_state") == "at ball / grasped" for r in res if r["success"]]
                row["agent_ends_at_ball"] = float(np.mean(ends)) if ends else None
                row["agent_trials"] = res
            if args.oracle:
                from baselines.oracle import make_policy as oracle_policy

                res_o = run_group(
                    lambda b: oracle_policy(b, env_kwargs), specs, cond, args.steps, args.window, env_kwargs
                )
                row["oracle_success"] = float(np.mean([r["success"] for r in res_o]))
                row["oracle_picked"] = float(np.mean([r["picked"] for r in res_o]))
                row["oracle_trials"] = res_o
            out["results"].append(row)
            summary = {
                k: (round(v, 3) if isinstance(v, float) else v)
                for k, v in row.items()
                if not k.endswith("trials")
            }
            print(json.dumps(summary), flush=True)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        files.write_json(args.json, out, indent=1)


if __name__ == "__main__":
    main()
