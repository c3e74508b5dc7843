"""A TCP proxy that delays every byte by a fixed time each way: the radio's latency,
since this kernel has no tc netem. Usage: delay_proxy.py LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_S"""

import heapq
import socket
import sys
import threading
import time


def pump(src: socket.socket, dst: socket.socket, delay: float) -> None:
    queue: list = []
    cond = threading.Condition()
    done = threading.Event()

    def reader():
        seq = 0
        try:
            while True:
                data = src.recv(65536)
                if not data:
                    break
                with cond:
                    heapq.heappush(queue, (time.monotonic() + delay, seq, data))
                    seq += 1
                    cond.notify()
        except OSError:
            pass
        done.set()
        with cond:
            cond.notify()

    threading.Thread(target=reader, daemon=True).start()
    try:
        while True:
            with cond:
                while not queue and not done.is_set():
                    cond.wait(0.1)
                if not queue and done.is_set():
                    break
                due, _, data = queue[0]
                wait = due - time.monotonic()
                if wait > 0:
                    cond.wait(wait)
                    continue
                heapq.heappop(queue)
            dst.sendall(data)
    except OSError:
        pass
    for s in (src, dst):
        try:
            s.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass


def main() -> None:
    lh, lp = sys.argv[1].rsplit(":", 1)
    th, tp = sys.argv[2].rsplit(":", 1)
    delay = float(sys.argv[3])
    srv = socket.create_server((lh, int(lp)))
    while True:
        client, _ = srv.accept()
        try:
            upstream = socket.create_connection((th, int(tp)))
        except OSError:
            client.close()
            continue
        for a, b in ((client, upstream), (upstream, client)):
            threading.Thread(target=pump, args=(a, b, delay), daemon=True).start()


if __name__ == "__main__":
    main()
