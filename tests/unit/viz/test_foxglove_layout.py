"""The Foxglove layout names only what the recording holds, and the shipped one is current."""

from __future__ import annotations

import json
from pathlib import Path

from dfcoa_net.fleet import fleet_setup
from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.maps import grid_from_config
from dfcoa_net.viz.layout import layout_for
from dfcoa_net.viz.scene import METRICS_SCHEMA, METRICS_TOPIC

REPO = Path(__file__).resolve().parents[3]


def _panels(node):
    if node.get("type") == "panel":
        yield node
    for item in node.get("items", []):
        yield from _panels(item["content"])


def test_the_shipped_layout_is_scenario1s_and_names_recorded_topics_only():
    sc, base = load_scenario(resolve_scenario("scenario1"))
    text = layout_for(fleet_setup(sc, grid_from_config(sc.map, base)))
    shipped = (REPO / "docs" / "foxglove" / "scenario1-layout.json").read_text()
    assert shipped.strip() == text  # regenerated, never hand-edited
    panels = {p["panelType"]: p for p in _panels(json.loads(text)["content"])}
    assert set(panels) == {"ThreeDee", "Plot", "Log"}
    three_d = panels["ThreeDee"]["config"]
    recorded = {"/map", "/plan", "/formation", "/fleet"} | {f"/ugv{i}/scan" for i in range(1, 5)}
    assert set(three_d["topics"]) == recorded and three_d["followTf"] == "map"
    assert three_d["cameraState"]["target"][:2] == [17.5, 17.5]  # the 35 m map's middle
    plots = [p for p in _panels(json.loads(text)["content"]) if p["panelType"] == "Plot"]
    fields = {s["value"].removeprefix(METRICS_TOPIC + ".") for p in plots
              for s in p["config"]["paths"]}
    assert fields <= set(METRICS_SCHEMA["properties"]) and "fce_m" in fields
