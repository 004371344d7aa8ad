"""The fleet in Foxglove's schemas: every message decodes with the schema it carries, and says
what the fleet did (map cells, frames, slots, the tick's formation error)."""

from __future__ import annotations

import math

import numpy as np
from foxglove_util import decode
from smallworld import small_grid, small_scenario

from dfcoa_net.fleet import fleet_setup
from dfcoa_net.state import Event, SensorFrame, TruthFrame, VLState
from dfcoa_net.viz.scene import METRICS_SCHEMA, FleetScene, encode, robot_colour


def _decode(enc):
    """Decode with nothing but the schema the message carries (what Foxglove does)."""
    return decode(enc.schema_name, enc.schema_encoding, enc.schema_data, enc.data)


def _scene(n=3):
    sc = small_scenario(formation={"n_agents": n})
    return FleetScene(fleet_setup(sc, small_grid(sc))), sc


def test_the_map_grid_holds_the_obstacles_in_the_map_frame():
    scene, sc = _scene()
    grid = scene.setup.grid
    topic, msg, t_ns = scene.start()[0]
    g = _decode(encode(msg))
    assert (topic, t_ns, g.frame_id, g.column_count) == ("/map", 0, "map", grid.blocked.shape[1])
    cells = np.frombuffer(g.data, np.uint8).reshape(grid.blocked.shape + (4,))
    assert (cells[..., 0] < 100).tolist() == grid.blocked.tolist()
    # the block at x 9-10 m, y 0.2-2 m: row 0 is the bottom, as in the grid
    row, col = int(1.0 / 0.1), int(9.5 / 0.1)
    assert grid.blocked[row, col] and cells[row, col, 0] < 100
    assert math.isclose(g.cell_size.x, grid.resolution_m)


def _truth(tick, poses, collisions=()):
    n = len(poses)
    return TruthFrame(tick, tick * 0.1, np.asarray(poses, float), np.zeros((n, 2)),
                      np.ones(n, bool), list(collisions), np.full(n, 4.0), 0)


def test_truth_gives_frames_bodies_and_the_ticks_formation_error():
    scene, sc = _scene()
    vl = VLState(7, 0.7, np.array([5.0, 5.0, 0.0]), np.zeros(2), False, 0.1)
    assert [t for t, _m, _n in scene.on("vl_state", vl)] == ["/formation", "/tf"]
    slots = scene.slots(vl)
    poses = np.column_stack([slots + [0.3, 0.0], np.zeros(3)])  # every robot 0.3 m ahead
    out = scene.on("truth", _truth(7, poses, [(1, "robot")]))
    topics = [t for t, _m, _n in out]
    assert topics[:2] == ["/tf", "/fleet"] and topics[-1] == "/metrics"
    assert all(n == 700_000_000 for _t, _m, n in out)  # simulated time: tick 7 x 0.1 s
    tf = _decode(encode(out[0][1]))
    assert [t.child_frame_id for t in tf.transforms] == ["ugv1", "ugv2", "ugv3"]
    assert math.isclose(tf.transforms[2].translation.x, poses[2, 0])
    fleet = _decode(encode(out[1][1]))
    colours = [(e.cylinders[0].color.r, e.cylinders[0].color.g) for e in fleet.entities]
    assert colours[1] == (np.float32(0.9), np.float32(0.1))  # in collision: red
    assert colours[0] != colours[1] != colours[2]
    metrics = out[-1][1]
    assert math.isclose(metrics["fce_m"], 0.3) and metrics["fse_m"] < 1e-9
    assert metrics["collisions"] == 1 and metrics["latency_max_ms"] == 4.0
    d = np.hypot(*(poses[0, :2] - poses[1, :2]))
    assert metrics["min_centre_distance_m"] <= d + 1e-9
    assert math.isclose(metrics["min_body_gap_m"],
                        metrics["min_centre_distance_m"] - 2 * sc.robot.body_radius_m)
    assert set(metrics) <= set(METRICS_SCHEMA["properties"])
    assert _decode(encode(metrics)) == metrics


def test_a_scan_is_a_laser_scan_in_its_robots_frame():
    scene, _ = _scene()
    ranges = np.linspace(1.0, 2.0, 9).astype(np.float32)
    frame = SensorFrame(2, 4, 0.4, -math.pi / 2, math.pi / 8, ranges, np.zeros(3), np.zeros(2))
    [(topic, msg, t_ns)] = scene.on("sensors", frame)
    scan = _decode(encode(msg))
    assert (topic, scan.frame_id, t_ns) == ("/ugv2/scan", "ugv2", 400_000_000)
    assert math.isclose(scan.end_angle, -math.pi / 2 + 8 * math.pi / 8, rel_tol=1e-6)
    assert np.allclose(scan.ranges, ranges)


def test_an_event_is_a_log_line_and_the_plan_is_sent_once():
    scene, _ = _scene()
    [(topic, msg, _)] = scene.on("event", Event("supervisor", "kill", "agent2", "start", 30,
                                                3.0, 1.7e9, "SIGKILL"))
    log = _decode(encode(msg))
    assert topic == "/events" and log.name == "supervisor" and "kill start agent2" in log.message
    assert [t for t, _m, _n in scene.start()] == ["/map", "/plan"]
    plan = scene.setup.plan.waypoints
    assert scene.on("vl_plan", type("P", (), {"waypoints": plan})()) == []  # start() had it
    [(topic, msg, _)] = scene.on("vl_plan", type("P", (), {"waypoints": plan[::2]})())
    line = _decode(encode(msg)).entities[0].lines[0]
    assert topic == "/plan" and len(line.points) == len(plan[::2])


def test_thirty_two_robots_get_thirty_two_distinct_colours():
    colours = [robot_colour(i) for i in range(32)]
    assert len({tuple(round(c, 2) for c in rgb) for rgb in colours}) == 32
    gaps = [max(abs(a - b) for a, b in zip(colours[i], colours[i + 1], strict=True))
            for i in range(31)]
    assert min(gaps) > 0.1  # neighbours in the list are not near-twins


def test_a_tick_beyond_the_mission_is_drawn_nowhere_and_moves_no_clock():
    scene, sc = _scene()
    far = 2**62  # a forged frame (the hostile test sends such)
    frame = SensorFrame(1, far, 0.0, 0.0, 0.1, np.ones(4, np.float32), np.zeros(3), np.zeros(2))
    assert scene.on("sensors", frame) == [] and scene.t_ns == 0
    assert scene.log_time_ns(frame) is None and scene.t_ns == 0
