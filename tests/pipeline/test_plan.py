"""The plan follows deterministically from the config; the scheduler orders, retries, reports."""

from __future__ import annotations

from pathlib import Path

import pytest

from pourgen.config import DatasetConfig, load_config
from pourgen.pipeline.executors import _Scheduler
from pourgen.pipeline.plan import plan_jobs

ROOT = Path(__file__).resolve().parents[2]


def test_plan_is_deterministic_and_complete():
    cfg = load_config(DatasetConfig, ROOT / "scenes" / "paper.toml")
    a, b = plan_jobs(cfg), plan_jobs(cfg)
    assert [j.as_dict() for j in a] == [j.as_dict() for j in b]
    sims = [j for j in a if j.kind == "simulate"]
    renders = [j for j in a if j.kind == "render"]
    assert len(sims) == 81 and len(renders) == 10_122, "the paper's dataset"
    assert len({j.params["seed"] for j in renders}) == len(renders), "every job its own seed"
    assert len({j.record for j in a}) == len(a), "every job its own record"
    negatives = sum(j.params["negative"] for j in renders)
    assert abs(negatives / len(renders) - 0.5) < 0.01
    assert all(r.deps == (f"simulate:{r.params['sim_id']}",) for r in renders)


def test_a_seed_draws_the_same_render_seeds_and_variables_in_every_version():
    """Pinned: a dataset seed's render jobs keep their seeds, negatives and variables, so a
    sequence deleted and redone, or a dataset extended later, matches the ones made before."""
    from pourgen.config import RenderConfig
    from pourgen.pipeline.plan import SimSource, plan_renders, render_generator
    from pourgen.render.variables import sample_render_variables

    config = RenderConfig(renders_per_sim=3, negative_share=0.34)
    jobs = plan_renders(5, config, [SimSource("cup-bowl-f60-slow", "sims/cup-bowl-f60-slow")])
    assert [j.params["seed"] for j in jobs] == [7351961066831363690, 673085777006735538, 1799873724682023674]
    assert [j.params["negative"] for j in jobs] == [True, False, False]
    drawn = [sample_render_variables(render_generator(j.params), config.viewpoints, j.params["variables"],
                                     j.params["negative"]) for j in jobs]
    assert [(v.viewpoint, v.background_video, v.pourer_texture, v.target_texture, v.reflectivity, v.ior, v.table,
             round(v.exposure_ev, 6)) for v in drawn] == [(41, 3, 2, 5, 0.2, 1.1, 1, -0.232204),
                                                          (10, 0, 0, 0, 0.0, 1.2, 2, -0.036249),
                                                          (31, 1, 4, 4, 0.2, 1.1, 2, 0.563448)]
    assert [v.negative for v in drawn] == [True, False, False]


def test_seed_changes_render_seeds_only_where_it_should():
    base = load_config(DatasetConfig, None, ['variants=["cup-bowl-*"]', "render.renders_per_sim=4"])
    other = load_config(DatasetConfig, None, ['variants=["cup-bowl-*"]', "render.renders_per_sim=4", "seed=1"])
    seeds = [j.params.get("seed") for j in plan_jobs(base) if j.kind == "render"]
    seeds_other = [j.params.get("seed") for j in plan_jobs(other) if j.kind == "render"]
    assert not set(seeds) & set(seeds_other)
    sims = [j.params for j in plan_jobs(base) if j.kind == "simulate"]
    sims_other = [j.params for j in plan_jobs(other) if j.kind == "simulate"]
    assert {p["seed"] for p in sims} == {0} and {p["seed"] for p in sims_other} == {1}, \
        "the dataset seed, recorded in the simulation's meta.json"
    assert [{**p, "seed": None} for p in sims] == [{**p, "seed": None} for p in sims_other], "physics has no seed"


def test_scheduler_orders_retries_and_propagates_failure(tmp_path):
    cfg = load_config(DatasetConfig, None, ['variants=["cup-bowl-f30-slow", "cup-bowl-f60-slow"]',
                                            "render.renders_per_sim=2"])
    jobs = plan_jobs(cfg)
    sched = _Scheduler(tmp_path, jobs, retries=1)
    first = sched.ready()
    assert [j.kind for j in first] == ["simulate", "simulate"], "renders wait for their simulation"
    ok, bad = first
    sched.succeeded(ok)
    assert sched.errored(bad, "boom", "log") is True, "retried once"
    again = sched.ready(limit=1)
    assert again == [bad]
    assert sched.errored(bad, "boom", "log") is False, "then reported"
    rest = sched.ready()
    assert {j.params["sim_id"] for j in rest} == {ok.params["variant_id"]}
    failed = sched.outcome.failed
    assert failed[bad.key].attempts == 2 and failed[bad.key].error == "boom"
    dependents = [k for k, f in failed.items() if f.error.startswith("not run")]
    assert len(dependents) == 2 and not sched.busy
    last = rest[0]
    assert sched.errored(last, "bad input", "log", kind="bad-input") is False, "no retry for a repeatable failure"
    assert failed[last.key].attempts == 1


def test_a_dataset_made_before_a_config_key_existed_still_resumes(tmp_path):
    """dataset.json from a version without a key (at its default now) is the same config;
    a changed value is another."""
    from pourgen.config import to_dict
    from pourgen.errors import UserError
    from pourgen.pipeline.generate import _canonical_dataset, _check_same

    cfg = load_config(DatasetConfig, ROOT / "scenes" / "demo.toml")
    older = to_dict(cfg)
    del older["render"]["ior"], older["sim"]["from"]
    _check_same(tmp_path, {"config": older}, to_dict(cfg), _canonical_dataset)
    changed = {**older, "seed": 1}
    with pytest.raises(UserError, match="another config"):
        _check_same(tmp_path, {"config": changed}, to_dict(cfg), _canonical_dataset)
    with pytest.raises(UserError, match="another config"):
        _check_same(tmp_path, {"config": {**older, "colour": "red"}}, to_dict(cfg), _canonical_dataset)
