"""`pioneer-viz`: a live Foxglove view of one robot.

Subscribes to the robot's Zenoh telemetry (``<p>/odom|sonar|status|nav``) and serves it over the
Foxglove WebSocket protocol (foxglove-sdk, ``[viz]`` extra) with the topics of `bridge/fox.py`.
Runs on a laptop or on the robot: the daemon itself is unchanged and never imports foxglove.

    pioneer-viz --name pioneer1 --connect tcp/robot.local:7447     # ws://127.0.0.1:8765
    # Foxglove or Lichtblick: "Open connection" -> Foxglove WebSocket -> ws://127.0.0.1:8765,
    # then import the layout docs/foxglove-layout.json (`pioneer-viz --write-layout FILE`).

Prints ``FOXGLOVE ws://HOST:PORT`` on stdout once serving (``--port 0`` picks a free port).
"""

from __future__ import annotations

import argparse
import queue
import sys
from collections.abc import Sequence

import zenoh

from .client_auth import add_client_flags, client_setup, stop_on_signals
from .version import add_version_flag


def layout_json() -> str:
    """The committed layout (docs/foxglove-layout.json): 3D view, energies, controller states,
    and the raw status."""
    import foxglove.layouts as fl

    three_d = fl.ThreeDeePanel(
        config=fl.ThreeDeeConfig(
            follow_tf="base_link",
            fixed_frame="odom",
            follow_mode="follow-position",
            topics={
                "/sonar/cones": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                "/sonar/echoes": fl.BaseRendererPointCloudTopicSettings(visible=True),
                "/nav/goal": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                "/nav/pose": fl.BaseRendererPoseTopicSettings(visible=True),
            },
        )
    )
    from control.navigator import NAMES as names  # the controllers the daemon runs

    energy = fl.PlotPanel(
        config=fl.PlotConfig(
            paths=[fl.PlotSeries(value="/nav/controllers.system_energy", label="V (system)")]
            + [
                fl.PlotSeries(value=f"/nav/controllers.controllers.{n}.energy", label=f"V {n}")
                for n in names
            ]
        )
    )
    states = fl.StateTransitionsPanel(
        config=fl.StateTransitionsConfig(
            paths=[
                fl.StateTransitionsSeries(
                    value=f"/nav/controllers.controllers.{n}.active", label=f"{n} (1 = active)"
                )
                for n in names
            ]
        )
    )
    status = fl.RawMessagesPanel(config=fl.RawMessagesConfig(topic_path="/raw/status"))
    layout = fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=2, content=three_d),
                fl.SplitItem(
                    proportion=1,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[
                            fl.SplitItem(proportion=1, content=energy),
                            fl.SplitItem(proportion=1, content=states),
                            fl.SplitItem(proportion=1, content=status),
                        ],
                    ),
                ),
            ],
        )
    )
    return layout.to_json()


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="pioneer-viz",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--host", default="127.0.0.1", help="WebSocket listen address")
    ap.add_argument("--port", type=int, default=8765, help="WebSocket port (0: any free port)")
    ap.add_argument("--write-layout", metavar="FILE", help="write the Foxglove layout and exit")
    add_client_flags(ap)
    add_version_flag(ap)
    args = ap.parse_args(argv)
    if args.write_layout:
        import json

        with open(args.write_layout, "w") as fh:
            fh.write(json.dumps(json.loads(layout_json()), indent=2) + "\n")
        return 0
    import foxglove

    from .fox import FoxgloveOut
    from .record import Tap

    prefix, conf = client_setup(ap, args)
    stop = stop_on_signals()
    ctx = foxglove.Context()
    out = FoxgloveOut(ctx)
    server = foxglove.start_server(
        name=f"pioneer-viz {prefix}", host=args.host, port=args.port, context=ctx
    )
    try:
        with zenoh.open(conf) as session:
            tap = Tap(session, prefix)
            print(f"FOXGLOVE ws://{args.host}:{server.port}  (keys {prefix}/*)", flush=True)
            was_alive = False
            try:
                while not stop.is_set():
                    if tap.alive.is_set() != was_alive:
                        was_alive = tap.alive.is_set()
                        print(f"daemon {'present' if was_alive else 'gone'}", flush=True)
                    try:
                        key, raw, ns = tap.inbox.get(timeout=0.2)
                    except queue.Empty:
                        continue
                    out.feed(key, raw, ns)
            finally:
                tap.close()
    finally:
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
