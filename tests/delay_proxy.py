"""A TCP proxy that makes a slow link: every byte it forwards, each way, arrives
``--delay-ms`` later, and with ``--stall-every S`` nothing at all gets through for
``--stall-for`` seconds every S seconds (a link that freezes, then catches up: no byte
is lost or reordered). Stands in for netem, which this kernel lacks.

    python tests/delay_proxy.py --listen 127.0.0.1:7448 --to 127.0.0.1:7447 --delay-ms 20

Prints ``listening`` once it accepts connections, and a line per stall.
"""

from __future__ import annotations

import argparse
import asyncio
import socket
import time


class Link:
    """The proxy's schedule: a fixed delay, and the stalls."""

    def __init__(self, delay: float, stall_every: float, stall_for: float) -> None:
        self.delay, self.stall_every, self.stall_for = delay, stall_every, stall_for
        self.stalled_until = 0.0

    async def stalls(self) -> None:
        while True:
            await asyncio.sleep(self.stall_every)
            self.stalled_until = time.monotonic() + self.stall_for
            print(f"stalling for {self.stall_for:g} s", flush=True)

    async def pipe(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        """Forward ``reader`` to ``writer``, each chunk ``delay`` after it came."""
        queue: asyncio.Queue = asyncio.Queue()

        async def deliver() -> None:
            while (item := await queue.get()) is not None:
                due, data = item
                while (wait := max(due, self.stalled_until) - time.monotonic()) > 0:
                    await asyncio.sleep(wait)
                writer.write(data)
                await writer.drain()
            writer.close()

        delivering = asyncio.ensure_future(deliver())
        try:
            while data := await reader.read(65536):
                queue.put_nowait((time.monotonic() + self.delay, data))
        except ConnectionError:
            pass
        queue.put_nowait(None)
        try:
            await delivering
        except ConnectionError:
            pass


def _nodelay(writer: asyncio.StreamWriter) -> None:
    writer.get_extra_info("socket").setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


async def serve(listen: tuple[str, int], to: tuple[str, int], link: Link) -> None:
    async def accept(client_r: asyncio.StreamReader, client_w: asyncio.StreamWriter) -> None:
        try:
            server_r, server_w = await asyncio.open_connection(*to)
        except OSError:
            client_w.close()
            return
        _nodelay(client_w)
        _nodelay(server_w)
        await asyncio.gather(link.pipe(client_r, server_w), link.pipe(server_r, client_w))

    server = await asyncio.start_server(accept, *listen)
    if link.stall_every:
        asyncio.ensure_future(link.stalls())
    print("listening", flush=True)
    async with server:
        await server.serve_forever()


def _address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host, int(port)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--listen", type=_address, required=True, metavar="HOST:PORT")
    p.add_argument("--to", type=_address, required=True, metavar="HOST:PORT")
    p.add_argument("--delay-ms", type=float, default=0.0, help="one-way delay, each way")
    p.add_argument("--stall-every", type=float, default=0.0, metavar="S", help="0: never stall")
    p.add_argument("--stall-for", type=float, default=1.5, metavar="S")
    args = p.parse_args()
    link = Link(args.delay_ms / 1000, args.stall_every, args.stall_for)
    try:
        asyncio.run(serve(args.listen, args.to, link))
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
