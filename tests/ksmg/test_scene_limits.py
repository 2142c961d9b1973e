"""Scene files past their limits: each is a SceneFileError naming the key and the allowed range."""

import copy

import pytest

from jcbp.ksmg.scenefile import MAX_CYCLES, SceneFileError, load_scene, scene_from_dict

BASE = {"robot": [{"model": "iiwa7"}]}


@pytest.mark.parametrize(
    "run, match",
    [
        (dict(cycle=1e-9), r"cycle must be in \[0.0001, 1\] s"),
        (dict(cycle=2.0), r"cycle must be in"),
        (dict(max_duration=1e9), f"at most {MAX_CYCLES}"),
        (dict(cycle=0.001, max_duration=MAX_CYCLES * 0.001 * 1.01), r"max_duration ≤ 200 s"),
        (dict(d_safe=-1000.0), r"d_safe must be in \[0, 1\] m"),
        (dict(d_safe=5.0), r"d_safe must be in"),
        (dict(K=1e6), r"K · cycle = 5000 ≥ 2"),
    ],
)
def test_run_settings_outside_their_ranges_are_refused(run, match):
    with pytest.raises(SceneFileError, match=match):
        scene_from_dict(dict(copy.deepcopy(BASE), run=run))


def test_deeply_nested_arrays_in_a_scene_file_are_a_scene_file_error(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[[robot]]\nmodel = "iiwa7"\nq_start = ' + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(SceneFileError, match="nested deeper than"):
        load_scene(p)
    p.write_text('[[robot]]\nmodel = "iiwa7"\nq_start = ' + "[" * 40 + "]" * 40 + "\n")
    with pytest.raises(SceneFileError, match=r"robot\[0\]\.q_start\[0\].*nested deeper than 16"):
        load_scene(p)


def test_a_task_gain_the_euler_step_cannot_follow_is_refused_before_the_run():
    from pathlib import Path

    from jcbp import ksmg
    from jcbp.ksmg.pipeline import PipelineError, run

    ex = Path(__file__).parents[2] / "examples" / "following_a_line"
    loaded = load_scene(ex / "scene.toml")
    text = (
        (ex / "task.task")
        .read_text()
        .replace("Coincident(P1, DeburringTool.TCP)", "Coincident(P1, DeburringTool.TCP, K=1e6)")
    )
    tasks = ksmg.parse_tasks(text, loaded.names, start_poses=loaded.start_poses)
    with pytest.raises(PipelineError, match=r"coincident has K = 1e\+06 1/s; K · cycle = 5000 ≥ 2"):
        run(loaded, tasks)
