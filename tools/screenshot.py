"""Screenshots of a Rerun recording in the real viewer, headless, without its notification toasts.

`rerun --headless --screenshot-to` shoots as soon as the file is loaded, while the viewer's
start-up toasts (software rasterizer, gRPC server, loading) still cover the right-hand panels.
This starts the headless viewer on the file, waits until the toasts have timed out, and asks
it for the screenshot through rerun-sdk's ViewerClient.

    python tools/screenshot.py FILE.rrd OUT.png [--size 1280x800] [--wait 12] [--port 9899]
        [--blueprint LAYOUT.rbl]

`--blueprint` opens a saved blueprint with the file (one view of it, for a picture of that
view alone).

Needs rerun-sdk==0.36.3 (tests/clients/requirements.txt) and a Vulkan driver
(`apt-get install mesa-vulkan-drivers`).
"""

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import time


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rrd")
    parser.add_argument("png")
    parser.add_argument("--size", default="1280x800")
    parser.add_argument("--wait", type=float, default=12.0, help="seconds before the shot")
    parser.add_argument("--port", type=int, default=0, help="default: a free port")
    parser.add_argument("--blueprint", help="a .rbl blueprint to open with the file")
    args = parser.parse_args()
    if args.port == 0:
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            args.port = probe.getsockname()[1]

    from rerun.experimental import ViewerClient

    rerun = shutil.which("rerun") or os.path.join(os.path.dirname(sys.executable), "rerun")
    viewer = subprocess.Popen(
        [rerun, "--headless", "--window-size", args.size, "--port", str(args.port), args.rrd]
        + ([args.blueprint] if args.blueprint else []),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        time.sleep(args.wait)
        client = ViewerClient.connect(f"rerun+http://127.0.0.1:{args.port}/proxy")
        png = os.path.abspath(args.png)
        client.save_screenshot(png)
        for _ in range(100):
            if os.path.exists(png) and os.path.getsize(png) > 0:
                break
            time.sleep(0.1)
        else:
            print(f"the viewer wrote no screenshot to {png}", file=sys.stderr)
            return 1
    finally:
        # The viewer and anything it started: a survivor would answer the next shot.
        os.killpg(viewer.pid, signal.SIGTERM)
        viewer.wait(timeout=10)
    print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
