"""Slow clients for tests/api/slow_clients.sh, on 127.0.0.1 only.

  slow_clients.py hold PORT N SRC SECONDS STATUS
      opens N connections from source address SRC (a 127.x.y.z address) to
      127.0.0.1:PORT, sends half a request header on each and holds them; writes
      "opened K" (K connected), then "open M" each time the count of connections the
      daemon has not closed changes, to the file STATUS; ends after SECONDS or when
      STATUS.stop exists. N is capped by the open-file limit (the first line says so).
  slow_clients.py trickle PORT SRC RATE SECONDS
      POST /shell with a 1 MB Content-Length, then RATE body bytes a second; prints the
      seconds until the daemon closed the connection, or "open" after SECONDS."""
import os
import resource
import select
import socket
import sys
import time

HALF = b"POST /shell HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: applicat"


def hold(port, n, src, seconds, status):
    soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    cap = max(0, soft - 64)
    if n > cap:
        n = cap
    socks = []
    out = open(status, "a")
    out.write("limit %d\n" % n)
    out.flush()
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setblocking(False)
        s.bind((src, 0))
        try:
            s.connect(("127.0.0.1", port))
        except BlockingIOError:
            pass
        socks.append(s)
    # wait for the connects, then send half a header on each (poll: fds past 1024)
    deadline = time.time() + 10
    pending = {s.fileno(): s for s in socks}
    connected = []
    p = select.poll()
    for fd in pending:
        p.register(fd, select.POLLOUT)
    while pending and time.time() < deadline:
        for fd, _ in p.poll(500):
            s = pending.pop(fd, None)
            if s is None:
                continue
            p.unregister(fd)
            if s.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR) == 0:
                try:
                    s.send(HALF)
                    connected.append(s)
                except OSError:
                    s.close()
            else:
                s.close()
    for s in pending.values():
        s.close()
    out.write("opened %d\n" % len(connected))
    out.flush()
    alive = {s.fileno(): s for s in connected}
    p = select.poll()
    for fd in alive:
        p.register(fd, select.POLLIN)
    last = -1
    end = time.time() + seconds
    while time.time() < end and not os.path.exists(status + ".stop"):
        for fd, _ in p.poll(100):
            s = alive.get(fd)
            if s is None:
                continue
            try:
                data = s.recv(4096)
            except OSError:
                data = b""
            if not data:              # closed by the daemon (refused, or a deadline)
                p.unregister(fd)
                del alive[fd]
                s.close()
        if len(alive) != last:
            last = len(alive)
            out.write("open %d\n" % last)
            out.flush()
    alive = alive.values()
    for s in alive:
        s.close()


def trickle(port, src, rate, seconds):
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind((src, 0))
    s.connect(("127.0.0.1", port))
    s.sendall(b"POST /shell HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: "
              b"application/x-draco\r\nContent-Length: 1048576\r\n\r\n")
    t0 = time.time()
    while time.time() - t0 < seconds:
        try:
            s.send(b"\0" * rate)
            r, _, _ = select.select([s], [], [], 1.0)
            if r and not s.recv(4096):
                break
        except OSError:
            break
    else:
        print("open")
        return
    print("%.1f" % (time.time() - t0))


if __name__ == "__main__":
    if sys.argv[1] == "hold":
        hold(int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], float(sys.argv[5]), sys.argv[6])
    else:
        trickle(int(sys.argv[2]), sys.argv[3], int(sys.argv[4]), float(sys.argv[5]))
