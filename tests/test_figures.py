"""Traces, belief overlays and the paper's figures (`toolreach trace`, `toolreach figures`)."""

from __future__ import annotations

import json
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

from aif_agent import AgentConfig, AIFAgent
from aif_agent.figures import figure_builders
from aif_agent.recorder import TraceRecorder, load_trace
from aif_agent.state import make_params
from aif_agent.units import extrinsic_update, extrinsic_update_components, prediction_errors
from toolreach_env.benchmark.cli import main

STEPS = 120


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short evaluate run (for figure e) with one recorded trace (for a-d)."""
    out = tmp_path_factory.mktemp("run")
    args = ["--trials", "2", "--steps", str(STEPS), "--workers", "1", "--no-progress"]
    assert main(["evaluate", "--agent", "aif", "--out", str(out), *args]) == 0
    assert (
        main(["trace", "--condition", "moving_both", "--trial", "1", "--out", str(out), "--no-progress"]) == 0
    )
    return out


def test_trace_has_every_step_and_the_run_protocol(run_dir: Path) -> None:
    arrays, meta = load_trace(run_dir / "traces" / "moving_both-001.npz")
    assert arrays["mu_ext"].shape == (1, STEPS, 5, 3, 3)  # steps taken from the run's config
    assert arrays["update"].shape == (1, STEPS, 5, 5, 3, 3)
    assert meta["condition"] == "moving_both" and meta["trial"] == 1 and meta["speed"] == 1.0
    np.testing.assert_allclose(arrays["s"][0].sum(axis=-1), 1.0, atol=1e-5)
    np.testing.assert_allclose(arrays["p_action"][0].sum(axis=-1), 1.0, atol=1e-5)
    record = next(
        json.loads(line)
        for line in (run_dir / "trials.jsonl").read_text().splitlines()
        if '"moving_both"' in line and '"trial": 1,' in line
    )
    # the traced trial replays the run's trial: same grasp step
    assert (record["pick_step"] or -1) == meta["grasp_step"]


def test_figures_are_written_and_not_blank(run_dir: Path) -> None:
    assert main(["figures", str(run_dir)]) == 0
    for name in ("fig_a_frames", "fig_b_evidence", "fig_c_dynamics", "fig_d_updates", "fig_e_scores"):
        image = np.asarray(imageio.imread(run_dir / "figures" / f"{name}.png"))
        assert image.shape[0] > 300 and image.shape[1] > 500
        assert image[..., :3].std() > 10, name  # not blank


def test_figures_have_the_paper_panels(run_dir: Path) -> None:
    arrays, meta = load_trace(run_dir / "traces" / "moving_both-001.npz")
    row = {k: v[0] for k, v in arrays.items() if k != "policies"}
    panels = {"a": 6, "b": 3, "c": 3, "d": 6}
    import matplotlib.pyplot as plt

    for key, build in figure_builders().items():
        fig = build(row, meta)
        assert len(fig.axes) == panels[key], key
        for ax in fig.axes:
            if key != "a" and ax.lines:
                assert ax.get_xlabel() or ax.get_title() or ax.get_ylabel()
        plt.close(fig)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["figures", "{empty}", "--only", "a"], "has no traces"),
        (["figures", "{run}", "--only", "a,z"], "unknown figure 'z'"),
        (["figures", "{run}", "--only", "b", "--trial", "7"], "no trace *-007"),
        (["figures", "{empty}", "--only", "e"], "not a run directory"),
        (
            ["trace", "--condition", "moving_both", "--trial", "2", "--trials", "2", "--out", "{empty}"],
            "trial=2 is out of range: expected an index in [0, 1]",
        ),
        (["trace", "--condition", "flying", "--out", "{empty}"], "condition='flying' is invalid"),
    ],
)
def test_bad_input_is_one_clear_error(
    run_dir: Path, tmp_path: Path, capsys, argv: list[str], message: str
) -> None:
    argv = [a.replace("{run}", str(run_dir)).replace("{empty}", str(tmp_path)) for a in argv]
    assert main(argv + (["--no-progress"] if argv[0] == "trace" else [])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("toolreach: error:") and message in err[0], err


def test_video_with_belief_overlays_is_playable(tmp_path: Path) -> None:
    out = tmp_path / "aif.mp4"
    argv = [
        "video",
        "--agent",
        "aif",
        "--condition",
        "moving_both",
        "--trial",
        "4",
        "--steps",
        "30",
        "--every",
        "3",
        "--out",
        str(out),
        "--no-progress",
    ]
    assert main(argv) == 0
    frames = [f for f in imageio.get_reader(out)]
    assert len(frames) == 11  # steps 0, 3, ..., 27 and the last one
    assert np.asarray(frames[-1]).std() > 5


def test_overlay_gives_ghost_arms_marker_and_state() -> None:
    import toolreach_env

    env = toolreach_env.ToolReachEnv(condition="moving_both")
    obs, _ = env.reset(seed=3)
    from aif_agent import make_policy

    policy = make_policy(1, {})
    policy.reset(obs)
    # without settling at reset (n_settle 0, the paper's) the potential configurations are
    # inferred over the first steps: the first Gauss-Newton step from the arm's posture
    # overshoots, the third is within 50 px of the tool
    for _ in range(5):
        action = policy.act(obs)
        obs, *_ = env.step(action[0])
    over = policy.overlay(0)
    assert [label for label, _, _ in over["arms"]] == ["tool configuration", "ball configuration"]
    for _, joints, _ in over["arms"]:
        assert joints.shape == (6, 2) and np.all(joints[0] == 0)  # base + levels 1-5, px
    # the tool configuration's hand is near the observed tool origin (px, not normalised)
    assert np.linalg.norm(over["arms"][0][1][4] - obs["tool"][0]) < 100
    assert over["markers"][0][1].shape == (2,)
    assert "/" in over["text"] and "->" in over["text"]
    env.close()


def test_trace_memory_of_3000_steps_is_under_50_mb() -> None:
    agent = AIFAgent(AgentConfig(), batch_size=4)
    per_step = TraceRecorder.bytes_per_step(len(agent.params.model.policies))
    assert per_step == 2752  # the number stated in the recorder's docstring
    recorder = TraceRecorder(agent, 3000, rows=[2])
    allocated = sum(a.nbytes for a in recorder.data.values())
    assert allocated == 3000 * per_step < 50e6


def test_recording_does_not_change_the_agent() -> None:
    import toolreach_env

    envs = [toolreach_env.ToolReachEnv(condition="moving_both") for _ in range(2)]
    obs = [e.reset(seed=20 + i)[0] for i, e in enumerate(envs)]

    def stack(o):
        return {k: np.stack([x[k] for x in o]) for k in o[0]}

    a, b = AIFAgent(batch_size=2), AIFAgent(batch_size=2)
    a.reset(stack(obs))
    b.reset(stack(obs))
    recorder = TraceRecorder(b, 40, rows=[1])
    for _ in range(40):
        act_a, act_b = a.act(stack(obs)), b.act(stack(obs))
        recorder.record()
        np.testing.assert_array_equal(act_a, act_b)
        obs = [e.step(x.astype(np.float32))[0] for e, x in zip(envs, act_a, strict=True)]
    assert recorder.t == 40
    np.testing.assert_allclose(recorder.data["action"][0, -1], act_a[1], atol=1e-6)
    for env in envs:
        env.close()


def test_a_trace_is_saved_whole_at_exactly_its_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Saved at the given name (numpy appends no ".npz"), atomically: a write that fails
    leaves the previous trace readable and no temporary file beside it."""
    import toolreach_env

    env = toolreach_env.ToolReachEnv(condition="moving_both")
    obs = env.reset(seed=5)[0]
    agent = AIFAgent(batch_size=1)
    agent.reset(obs)
    recorder = TraceRecorder(agent, 3)
    for _ in range(3):
        obs = env.step(agent.act(obs)[0].astype(np.float32))[0]
        recorder.record()
    env.close()
    for name in ("trace.npz", "trace-without-suffix"):
        assert recorder.save(tmp_path / name, condition="moving_both") == tmp_path / name
        arrays, meta = load_trace(tmp_path / name)
        assert arrays["action"].shape == (1, 3, 4)
        assert meta["levels"] == {"hand": 3, "virtual": 4} and meta["condition"] == "moving_both"

    def disk_full(handle: object, **arrays: object) -> None:
        handle.write(b"half a zip file")  # type: ignore[attr-defined]
        raise OSError("No space left on device")

    monkeypatch.setattr(np, "savez_compressed", disk_full)
    with pytest.raises(OSError, match="No space"):
        recorder.save(tmp_path / "trace.npz")
    monkeypatch.undo()
    assert load_trace(tmp_path / "trace.npz")[0]["action"].shape == (1, 3, 4)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trace-without-suffix", "trace.npz"]


def test_update_components_sum_to_the_extrinsic_update() -> None:
    rng = np.random.default_rng(0)
    params = make_params(AgentConfig())
    b = 3
    mu_int = rng.normal(0, 0.3, (b, 5, 3, 2))
    mu_int[..., 1] = np.abs(mu_int[..., 1]) + 0.1
    mu_ext = rng.normal(0, 0.5, (b, 5, 3, 3))
    mu_ext1 = rng.normal(0, 0.1, (b, 5, 3, 3))
    err = prediction_errors(
        mu_int, mu_ext, params.base, rng.normal(size=(b, 4)), rng.normal(size=(b, 5, 3, 2)), params.vis_mask
    )
    dyn = rng.normal(0, 0.1, (b, 5, 3, 3))
    parts = extrinsic_update_components(mu_int, mu_ext1, err, params.pi_ext, params.pi_vis, dyn)
    total, _ = extrinsic_update(
        mu_int, mu_ext1, err, params.pi_ext * err.eps_ext, params.pi_vis, np.zeros_like(dyn), dyn
    )
    np.testing.assert_allclose(parts.sum(axis=1), total, atol=1e-12)
