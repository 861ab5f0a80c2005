"""The telemetry's topics and frames, and the Foxglove layout that shows them (shipped in the
package, written beside every ``flight.mcap``: open both in Foxglove)."""

from __future__ import annotations

MCAP_FILE = "flight.mcap"
CLOCK_METADATA = "beesight.clock"  # the MCAP metadata record tying the loop clock to Unix time
LAYOUT_FILE = "foxglove-layout.json"
TOPIC_IMAGE = "/camera/image"
TOPIC_FLOW = "/camera/flow"
TOPIC_REGIONS = "/flow/regions"
TOPIC_CONTROL = "/control/decision"
TOPIC_SETPOINT = "/control/setpoint"
TOPIC_VEHICLE = "/vehicle/state"
TOPIC_FRONTAL = "/control/frontal"
TOPIC_TF = "/tf"
TOPIC_LOG = "/log"
FRAME_ODOM = "odom"  # the autopilot's local NED origin, drawn as Foxglove's FLU: x north, y west
FRAME_BODY = "base_link"


def layout_json() -> str:
    """The Foxglove layout for beesight's channels: camera with the flow drawn over it, a 3-D
    view of the vehicle's pose, the L/M/R, fuzzy, setpoint and frontal-evidence plots, the log."""
    import foxglove.layouts as fl

    def plot(title: str, *paths: tuple[str, str]) -> fl.PlotPanel:
        series = [fl.PlotSeries(value=v, label=label) for v, label in paths]
        return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=series))

    image = fl.ImagePanel(
        title="camera and flow",
        config=fl.ImageConfig(image_mode=fl.ImageModeConfig(image_topic=TOPIC_IMAGE)),
    )
    plots = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(
                content=plot(
                    "L / M / R flow (0-10)",
                    (f"{TOPIC_REGIONS}.left", "left"),
                    (f"{TOPIC_REGIONS}.middle", "middle"),
                    (f"{TOPIC_REGIONS}.right", "right"),
                )
            ),
            fl.SplitItem(
                content=plot(
                    "fuzzy outputs",
                    (f"{TOPIC_CONTROL}.angle", "angle"),
                    (f"{TOPIC_CONTROL}.speed", "speed"),
                )
            ),
            fl.SplitItem(
                content=plot(
                    "setpoints (m/s)",
                    (f"{TOPIC_SETPOINT}.forward_m_s", "forward"),
                    (f"{TOPIC_SETPOINT}.right_m_s", "sidestep"),
                )
            ),
            fl.SplitItem(
                content=plot(
                    "frontal stage: what it decided from (m)",
                    (f"{TOPIC_FRONTAL}.ahead_m", "in the path"),
                    (f"{TOPIC_FRONTAL}.map_forward_m", "map forward (lanes)"),
                    (f"{TOPIC_FRONTAL}.map_left_m", "map left"),
                    (f"{TOPIC_FRONTAL}.map_right_m", "map right"),
                )
            ),
            fl.SplitItem(content=fl.LogPanel(title="companion log")),
        ],
    )
    left = fl.SplitContainer(
        direction="column",
        items=[fl.SplitItem(content=image), fl.SplitItem(content=fl.ThreeDeePanel())],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row", items=[fl.SplitItem(content=left), fl.SplitItem(content=plots)]
        )
    ).to_json()
