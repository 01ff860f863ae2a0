"""Default layouts (Rerun blueprints) of the review recordings: views named for the question they answer.

A flight opens on "Where did it fly?" (the top view) with the events beneath it and four plots beside
it on the vehicle's clock; a learning run opens on the demonstration and its subgoals beside the
sampler's convergence, on the ``sweep`` timeline (the demonstration's own series are in a second tab,
on ``demo_time``). The time panel is collapsed to its playback bar; the blueprint and selection panels
are collapsed.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from groundstation.review.geometry import Extent

Range = tuple[float, float]

FLIGHT_TOP_VIEW = "Where did it fly? (y east, z up, m)"
FLIGHT_PLOTS = {
    "altitude": "Did it hold altitude? (m)",
    "speed": "Which way did it move? (m/s)",
    "roll": "Did it hold attitude? Roll (deg, unwrapped)",
    "mission_item": "Which mission item was it flying?",
}
EVENTS_VIEW = "What happened, when?"
LEARN_TOP_VIEW = "What did the demonstration aim at? (y east, z up, m)"
LEARN_PLOTS = {
    "log_posterior": "Did the sampler converge? Log posterior per sweep",
    "partitions": "How many partitions per sweep?",
    "altitude": "Demonstrated altitude (m, on demo_time)",
    "roll": "Demonstrated roll (deg, on demo_time)",
}


EVENT_COLUMNS = rrb.archetypes.TextLogColumns(
    text_log_columns=[
        rrb.components.TextLogColumn("EntityPath", visible=False),
        rrb.components.TextLogColumn("LogLevel"),
        rrb.components.TextLogColumn("Body"),
    ]
)
"""Time, level and text of each event (every event is on ``/events``: its path says nothing)."""


def top_view(name: str, bounds: Extent, exclude: tuple[str, ...] = ()) -> rrb.Spatial2DView:
    """The vertical plane, opened on ``bounds`` (planar metres; the view's y axis points down)."""
    return rrb.Spatial2DView(
        origin="/plane",
        name=name,
        contents=["$origin/**", *(f"- {e}" for e in exclude)],
        visual_bounds=rrb.VisualBounds2D(
            x_range=(bounds.y_min_m, bounds.y_max_m), y_range=(-bounds.z_max_m, -bounds.z_min_m)
        ),
    )


def plot(
    name: str, entities: list[str], y_range: Range | None = None, axis_x: rrb.TimeAxis | None = None
) -> rrb.TimeSeriesView:
    """A time-series view of ``entities`` with its legend top left, an optional fixed y range and time axis."""
    return rrb.TimeSeriesView(
        origin="/",
        contents=entities,
        name=name,
        axis_x=axis_x,
        axis_y=rrb.ScalarAxis(range=y_range) if y_range is not None else None,
        plot_legend=rrb.PlotLegend(rrb.components.Corner2D.LeftTop),
    )


def flight_blueprint(bounds: Extent, ranges: dict[str, Range]) -> rrb.Blueprint:
    """Top view and events on the left, altitude, speed, roll and mission-item plots stacked on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                top_view(FLIGHT_TOP_VIEW, bounds, exclude=("/plane/demo/partitions",)),
                rrb.TextLogView(origin="/events", name=EVENTS_VIEW, columns=EVENT_COLUMNS),
                row_shares=[2.3, 1],
            ),
            rrb.Vertical(
                plot(FLIGHT_PLOTS["altitude"], ["/telemetry/altitude_m", "/demo/altitude_m"], ranges.get("altitude")),
                plot(FLIGHT_PLOTS["speed"], ["/telemetry/speed_m_s/**"], ranges.get("speed")),
                plot(FLIGHT_PLOTS["roll"], ["/telemetry/roll_deg", "/demo/roll_deg"], ranges.get("roll")),
                plot(
                    FLIGHT_PLOTS["mission_item"],
                    ["/telemetry/mission_item", "/telemetry/reached_item"],
                    ranges.get("mission_item"),
                ),
            ),
            column_shares=[1.2, 1],
        ),
        rrb.TimePanel(state="collapsed", timeline="vehicle_time"),
        collapse_panels=True,
    )


def learn_blueprint(bounds: Extent) -> rrb.Blueprint:
    """Top view on the left; on the right the sampler's two traces (active tab) or the demonstration's series."""
    return rrb.Blueprint(
        rrb.Horizontal(
            top_view(LEARN_TOP_VIEW, bounds, exclude=("/plane/demo/partitions",)),
            rrb.Tabs(
                rrb.Vertical(
                    plot(LEARN_PLOTS["log_posterior"], ["/learn/log_posterior"]),
                    plot(LEARN_PLOTS["partitions"], ["/learn/partitions"]),
                    name="Sampler (timeline sweep)",
                ),
                rrb.Vertical(
                    plot(LEARN_PLOTS["altitude"], ["/demo/altitude_m"]),
                    plot(LEARN_PLOTS["roll"], ["/demo/roll_deg"]),
                    name="Demonstration (timeline demo_time)",
                ),
                active_tab=0,
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="collapsed", timeline="sweep"),
        collapse_panels=True,
    )


VIEW_3D = {
    "learn": "What did the flight aim at? (3-D: x east, y north, z up, m of home)",
    "flight": "Where did it fly? (3-D: x east, y north, z up, m of home)",
    "height": "Height above home (m)",
}


def view_3d(name: str) -> rrb.Spatial3DView:
    """The 3-D view of everything under ``/world`` (east, north, up; right-handed, z up)."""
    return rrb.Spatial3DView(origin="/world", name=name, contents=["$origin/**"])


def learn3d_blueprint(height_entities: list[str]) -> rrb.Blueprint:
    """3-D view on the left; on the right the sampler's two traces (active tab) or the height over time."""
    return rrb.Blueprint(
        rrb.Horizontal(
            view_3d(VIEW_3D["learn"]),
            rrb.Tabs(
                rrb.Vertical(
                    plot(LEARN_PLOTS["log_posterior"], ["/learn/log_posterior"]),
                    plot(LEARN_PLOTS["partitions"], ["/learn/partitions"]),
                    name="Sampler (timeline sweep)",
                ),
                plot(VIEW_3D["height"], height_entities),
                active_tab=0,
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="collapsed", timeline="sweep"),
        collapse_panels=True,
    )


def flight3d_blueprint(height_entities: list[str]) -> rrb.Blueprint:
    """3-D view of the log's flights on the left, their height on the vehicle's clock on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(view_3d(VIEW_3D["flight"]), plot(VIEW_3D["height"], height_entities), column_shares=[3, 1]),
        rrb.TimePanel(state="collapsed", timeline="vehicle_time"),
        collapse_panels=True,
    )
