"""The Foxglove layout of a run: the sensor velocities, z_A, the nine voltage commands and the loop
latency, for the live view (``foxglove_node``) and for opening a recorded ``sil.mcap``.

Built with the Foxglove SDK's layout types (``foxglove.layouts``) from the tail config's channel
names and the namespace, so a config with other sensors or patches gets its own; the packaged
``config/foxglove_layout.json`` is the default tail's in ``/tail``, written by
``python -m tail_buffet_ros.analysis.foxglove_layout > config/foxglove_layout.json`` (a test keeps
it so). Plant-time axes (``header.stamp``): a lockstep run, faster than real time, plots right.
The latency plot reads the live view's ``loop_latency`` channel (the plant's measured round trip):
a recording has no such topic; ``tail-buffet analyze`` plots its latency.
"""

from __future__ import annotations

from typing import Sequence

from .. import interface

#: Seconds of plant time the plots show, following the newest message.
WINDOW_S = 5.0
LATENCY_SERIES = tuple(
    interface.duration_key(name, stat, "ms")
    for name, stat in (
        (interface.ROUND_TRIP, "p50"),
        (interface.ROUND_TRIP, "p99"),
        (interface.COMPUTE, "p99"),
    )
)


def layout(cfg, namespaces: Sequence[str] = (interface.NAMESPACE,)):
    """The layout (``foxglove.layouts.Layout``) of ``cfg``'s channels in ``namespaces``: the
    four plots, in a tab per namespace when there are several (twin tails)."""
    import foxglove.layouts as fl

    views = [_view(fl, cfg, ns) for ns in namespaces]
    if len(views) == 1:
        return fl.Layout(content=views[0])
    tabs = [fl.TabItem(title=ns, content=v) for ns, v in zip(namespaces, views)]
    return fl.Layout(content=fl.TabContainer(tabs=tabs))


def _view(fl, cfg, namespace: str):
    """The four plots of one tail in ``namespace``."""
    ch = interface.channels(cfg)

    def topic(t: interface.Topic | str) -> str:
        return interface.resolved(t.name if isinstance(t, interface.Topic) else t, namespace)

    def plot(title: str, series: list[tuple[str, str]], stamped: bool = True):
        return fl.PlotPanel(
            title=title,
            config=fl.PlotConfig(
                paths=[
                    fl.PlotSeries(
                        value=path,
                        label=label,
                        enabled=True,
                        timestamp_method="headerStamp" if stamped else "receiveTime",
                    )
                    for path, label in series
                ],
                show_legend=True,
                time_window_mode="sliding",
                following_view_width=WINDOW_S,
            ),
        )

    sensors = plot(
        "sensor velocities (m/s)",
        [(f"{topic(interface.SENSORS)}.velocity[{i}]", n) for i, n in enumerate(ch.sensors)],
    )
    displacement = plot(
        f"z at {ch.monitor} (m)",
        [(f"{topic(interface.MONITOR)}.position[0]", ch.monitor_names[0])],
    )
    voltages = plot(
        "voltage commands (V)",
        [(f"{topic(interface.COMMANDS)}.effort[{i}]", n) for i, n in enumerate(ch.patches)],
    )
    latency = plot(
        "loop latency (ms, live view)",
        [(f"{topic('loop_latency')}.{name}", name) for name in LATENCY_SERIES],
        stamped=False,
    )

    def column(*panels):
        return fl.SplitContainer(
            direction="column", items=[fl.SplitItem(content=p) for p in panels]
        )

    return fl.SplitContainer(
        direction="row",
        items=[
            fl.SplitItem(content=column(sensors, displacement)),
            fl.SplitItem(content=column(voltages, latency)),
        ],
    )


def layout_json(cfg, namespaces: Sequence[str] = (interface.NAMESPACE,)) -> str:
    """The layout as the JSON a Foxglove user imports (*Layouts*, *Import from file*)."""
    import json

    return json.dumps(json.loads(layout(cfg, namespaces).to_json()), indent=2) + "\n"


if __name__ == "__main__":
    from ..config.tail import load_config

    print(layout_json(load_config(None)), end="")
