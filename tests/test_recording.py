"""`--rerun` recordings: one .rrd per run, read back with the installed rerun-sdk's own
reader (`rerun.chunk.RrdReader`, rerun-sdk 0.41), with the expected entities on the
`sim_time` timeline, JPEG camera images, the collision event and a default blueprint."""

from __future__ import annotations

import textwrap

import cv2
import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from bridgead.interface import CAMERA_NAMES, Plan, PlanAux
from campaigns.jobs import RunJob, plan_jobs
from campaigns.recording import TIMELINE, RerunRecorder, RerunRecorderFactory, lateral_error
from campaigns.runner import RunOptions, execute_run
from campaigns.schema import load_campaign

CAMPAIGN = textwrap.dedent("""
    name: rerun-test
    seed: 3
    runs_per_scenario: 1
    duration_s: 4
    planner: {name: no_action}
    controller: {name: mpc}
    render: {width: 352, height: 128}
    scenarios:
      - id: parked-car
        type: stationary
        world: straight
        ego: {speed_mps: 12}
        actors:
          - kind: car
            target: true
            waypoints: [[0.0, 30.0, 0.0]]
""")


def read_entities(path) -> dict[str, list[pa.RecordBatch]]:
    """entity path -> its chunks' record batches, as the rerun-sdk reads the file."""
    out: dict[str, list[pa.RecordBatch]] = {}
    for chunk in RrdReader(path).stream():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def column(batches: list[pa.RecordBatch], suffix: str) -> list:
    """The values of the column ending in `suffix`, over all rows; component columns hold a
    list per row (a batch of instances), flattened here."""
    values = []
    for batch in batches:
        for name in batch.schema.names:
            if name.endswith(suffix):
                for row in batch.column(name).to_pylist():
                    values += row if isinstance(row, list) else [row]
    return values


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("rerun")
    path = out / "campaign.yaml"
    path.write_text(CAMPAIGN)
    campaign = load_campaign(path)
    job = plan_jobs(campaign)[0]
    row = execute_run(campaign, job, RunOptions(hooks_factory=RerunRecorderFactory(out)))
    assert row["status"] == "ok", row["error"]
    files = sorted((out / "rerun").glob("*.rrd"))
    return row, files, read_entities(files[0])


def test_one_recording_per_run(recorded):
    row, files, _ = recorded
    assert [f.name for f in files] == ["parked-car__000.rrd"]
    reader = RrdReader(files[0])
    assert len(reader.recordings()) == 1
    (blueprint,) = reader.blueprints()          # the default layout travels with the file
    views = set()
    for chunk in reader.stream(store=blueprint):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            kind = batch.column("ViewBlueprint:class_identifier").to_pylist()[0][0]
            origin = batch.column("ViewBlueprint:space_origin").to_pylist()[0][0]
            views.add((kind, origin))
    # opening the file shows the six cameras and the bird's-eye scene at once
    assert {("2D", f"cameras/{cam}") for cam in CAMERA_NAMES} | {("3D", "world")} <= views


def test_expected_entities_on_the_sim_time_timeline(recorded):
    _, _, ents = recorded
    for cam in CAMERA_NAMES:
        assert f"/cameras/{cam}" in ents
    static = ["/world/map/lane_divider", "/world/map/road_boundary", "/world/route", "/world/ego/footprint"]
    timed = ["/world/ego", "/world/actors", "/world/plan", "/world/mpc", "/world/driven",
             "/scalars/speed_mps", "/scalars/steering_rad/request", "/scalars/acceleration_mps2/request",
             "/scalars/lateral_error_m", "/scalars/solve_ms", "/scalars/nns", "/world/collision"]
    for name in static + timed:
        assert name in ents, f"missing {name}; have {sorted(ents)}"
    for name in timed:
        names = ents[name][0].schema.names
        assert TIMELINE in names and "log_time" not in names, (name, names)
    # images at the planner rate (2 Hz): about 2 per simulated second until the collision
    sim = column(ents["/cameras/CAM_FRONT"], TIMELINE)
    assert len(sim) >= 3


def test_camera_images_are_jpeg_of_the_render_size(recorded):
    _, _, ents = recorded
    batches = ents["/cameras/CAM_BACK"]
    assert set(column(batches, "media_type")) == {"image/jpeg"}
    blob = column(batches, "EncodedImage:blob")[0]
    data = np.frombuffer(bytes(blob), dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_COLOR)
    assert image.shape == (128, 352, 3)


def test_collision_event_with_impact_speed(recorded):
    row, _, ents = recorded
    assert row["collided"] and row["v_i"] > 1.0
    texts = column(ents["/events/log"], "TextLog:text")
    hits = [t for t in texts if "collision" in t]
    assert hits and f"{row['v_i']:.2f} m/s" in hits[0]
    labels = column(ents["/world/collision"], "Points3D:labels")
    assert labels == [f"impact {row['v_i']:.2f} m/s"]
    # at the collision time on the timeline
    when = column(ents["/world/collision"], TIMELINE)[0]
    seconds = when.total_seconds() if hasattr(when, "total_seconds") else when / 1e9
    assert seconds == pytest.approx(row["collision_time_s"], abs=1e-6)
    assert column(ents["/scalars/nns"], "Scalars:scalars") == [pytest.approx(row["nns"])]


def test_planner_aux_is_drawn_with_track_ids(tmp_path):
    from worlds import ActorSpec, build_world
    world = build_world("straight", actors=[ActorSpec(kind="car", waypoints=[(0.0, 25.0, 0.0)],
                                                      target=True, actor_id=1)],
                        ego_speed=10.0, render_size=(64, 32))
    try:
        state = world.reset()
        rec = RerunRecorder(tmp_path / "aux.rrd")
        rec.on_start(world, None, RunJob("aux", 0, 1))
        from campaigns.observation import build_observation
        obs = build_observation(world, world.route, False, True)
        traj = np.stack([np.arange(1, 7) * 5.0, np.zeros(6)], axis=1)
        aux = PlanAux(boxes=np.array([[25.0, 0.0, 0.8, 4.5, 1.9, 1.6, 0.0]]), box_scores=np.array([0.8]),
                      box_classes=["car"], track_ids=np.array([42]),
                      motion=np.zeros((1, 2, 12, 2)) + [25.0, 0.0], motion_scores=np.array([[0.6, 0.4]]),
                      plan_modes=np.stack([traj, traj * 0.5]), plan_scores=np.array([0.9, 0.1]),
                      chosen_mode=0)
        rec.on_plan(0.0, obs, Plan(trajectory=traj, aux=aux))
        rec.on_end({"status": "ok", "sim_time_s": 0.0, "nns": 5.0, "progress": 1.0})
    finally:
        world.close()
    ents = read_entities(tmp_path / "aux.rrd")
    assert column(ents["/world/detections"], "Boxes3D:labels") == ["#42 car 0.80"]
    assert "/world/motion" in ents and "/world/plan_modes" in ents
    assert state is not None


def test_a_run_that_failed_early_still_leaves_a_readable_file(tmp_path):
    rec = RerunRecorder(tmp_path / "err.rrd")
    rec.on_end({"status": "error", "error": "RuntimeError: planner failed\ntraceback ..."})
    texts = column(read_entities(tmp_path / "err.rrd")["/events/log"], "TextLog:text")
    assert any("run error: RuntimeError: planner failed" in t for t in texts)


def test_lateral_error_is_distance_to_the_reference():
    ref = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    assert lateral_error(ref, 5.0, 1.5) == pytest.approx(1.5)
    assert lateral_error(ref, 25.0, 0.0) == pytest.approx(5.0)
