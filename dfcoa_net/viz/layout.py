"""The Foxglove layout that opens a recording (or the live view) with a useful view
(docs/design.md section 9, "Foxglove"), built with ``foxglove.layouts`` so that Foxglove's own
classes check its fields.

Left, a 3D panel seen from above, fixed to the map frame: the map, the VL's plan, the
formation's slots, every body, every scan in its robot's colour and the MCL estimates.
Right, two plots over simulated time (the tick's formation errors E_c and E_s, in metres;
the nearest two bodies, centre to centre and body to body, in metres) above the event log.
"""

from __future__ import annotations

import foxglove.layouts as fl

from dfcoa_net.viz.scene import METRICS_TOPIC, robot_colour


def _hex(rgb) -> str:
    return "#" + "".join(f"{round(255 * c):02x}" for c in rgb)


def layout_for(setup) -> str:
    """The layout of one mission (a ``fleet.Setup``): its fleet, its map's middle and size."""
    g = setup.grid
    w, h = g.blocked.shape[1] * g.resolution_m, g.blocked.shape[0] * g.resolution_m
    return fleet_layout(setup.n_agents, (g.origin_xy[0] + w / 2, g.origin_xy[1] + h / 2),
                        max(w, h))


def fleet_layout(n_agents: int, centre_xy: tuple[float, float], extent_m: float) -> str:
    """The layout's JSON for a fleet of ``n_agents`` on a map centred at ``centre_xy``,
    ``extent_m`` across."""
    topics: dict = {
        "/map": fl.BaseRendererGridTopicSettings(visible=True, color_mode="rgba-fields",
                                                 draw_behind=True),
        "/plan": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
        "/formation": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
        "/fleet": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
    }
    for i in range(n_agents):
        colour = _hex(robot_colour(i))
        topics[f"/ugv{i + 1}/scan"] = fl.BaseRendererLaserScanTopicSettings(
            visible=True, color_mode="flat", flat_color=colour, point_size=3.0)
    view = fl.ThreeDeePanel(title="fleet", config=fl.ThreeDeeConfig(
        follow_tf="map", follow_mode="follow-none", topics=topics,
        camera_state=fl.ThreeDeeCameraState(
            perspective=False, distance=1.2 * extent_m, phi=0.0, theta_offset=0.0,
            target=(centre_xy[0], centre_xy[1], 0.0), target_offset=(0.0, 0.0, 0.0))))

    def plot(title: str, label: str, fields: list[tuple[str, str]]) -> fl.PlotPanel:
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=f"{METRICS_TOPIC}.{f}", label=name, enabled=True,
                                 timestamp_method="receiveTime") for f, name in fields],
            show_legend=True, x_axis_val="timestamp", y_axis_label=label))

    errors = plot("formation error (m)", "m", [("fce_m", "E_c centroid (Eq. 6)"),
                                               ("fse_m", "E_s shape (Eq. 7)")])
    nearest = plot("nearest two robots (m)", "m", [
        ("min_centre_distance_m", "centre to centre"), ("min_body_gap_m", "body to body")])
    log = fl.LogPanel(title="events", config=fl.LogConfig(topic_to_render="/events"))
    side = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=1, content=errors), fl.SplitItem(proportion=1, content=nearest),
        fl.SplitItem(proportion=1, content=log)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=2, content=view), fl.SplitItem(proportion=1, content=side)
    ])).to_json()
