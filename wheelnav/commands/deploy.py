"""``wheelnav deploy --config chair.yaml [--controller NAME] [--policy PATH] [--duration S] [--json]``.

Runs the 10 Hz loop on the chair's serial devices (deploy.runtime) and records the session in MCAP
under the config's log directory. Ctrl-C or SIGTERM: emergency stop, then a clean shutdown.
"""

from __future__ import annotations

import argparse
import json
import signal
import time
from pathlib import Path

from deploy.runtime import CONTROLLERS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="chair.yaml (ChairConfig); required unless --virtual")
    parser.add_argument("--controller", choices=sorted(CONTROLLERS), help="override controller.name")
    parser.add_argument("--policy", help="model file of a learned policy (controller.policy)")
    parser.add_argument("--duration", type=float, default=None, help="stop after S seconds (default: run)")
    parser.add_argument("--log-dir", help="override log.directory")
    parser.add_argument("--json", action="store_true", help="print the end-of-session summary as JSON")
    from wheelnav.commands.virtual_deploy import add_virtual_arguments

    add_virtual_arguments(parser)


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from classic.errors import ConfigError

    if args.virtual:
        from wheelnav.commands.virtual_deploy import run_virtual_command

        return run_virtual_command(args)
    if not args.config:
        raise ConfigError("--config is required (or --virtual)")

    from deploy.config import load_chair_config
    from deploy.log import LogWriter
    from deploy.runtime import MonotonicClock, Runtime, make_controller, open_devices

    overrides = {k: v for k, v in (("name", args.controller), ("policy", args.policy)) if v is not None}
    config = load_chair_config(args.config, **overrides)
    if args.log_dir:
        config = dataclasses.replace(config, log=dataclasses.replace(config.log, directory=args.log_dir))
    controller = make_controller(config.controller)
    clock = MonotonicClock()
    path = Path(config.log.directory) / time.strftime("wheelnav-%Y%m%d-%H%M%S.mcap")
    writer = LogWriter(path, config.log)
    devices = open_devices(config, clock.now())
    runtime = Runtime(config, devices, controller, clock, writer)

    def on_term(signum, _frame):
        runtime.request_estop()
        runtime.request_stop()

    signal.signal(signal.SIGTERM, on_term)
    interrupted = False
    try:
        runtime.run(args.duration)
    except KeyboardInterrupt:
        interrupted = True
        runtime.request_estop()
        runtime.tick()  # one more tick sends the emergency stop
    finally:
        runtime.shutdown()
    summary = {"log": str(path), **runtime.summary(), "interrupted": interrupted}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"log: {path}")
        print(
            f"ticks {summary['ticks']}, overruns {summary['overruns']} "
            f"(max late {summary['max_late_s']:.3f} s), controller errors {summary['controller_errors']}, "
            f"final state {summary['state']}"
        )
    return 130 if interrupted else 0
