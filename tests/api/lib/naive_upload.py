"""A naive HTTP client for tests/api/linger.sh: sends the whole request (headers and a body
of N zero bytes, no Expect: 100-continue) before reading anything, then reads the answer.
Prints the status code, or "reset" when the connection was reset before an answer arrived.
usage: naive_upload.py PORT PATH BYTES CONTENT-TYPE"""
import socket
import sys

port, path, n, ctype = int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), sys.argv[4]
s = socket.create_connection(("127.0.0.1", port), timeout=30)
head = (f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: {ctype}\r\n"
        f"Content-Length: {n}\r\n\r\n").encode()
block = bytes(65536)
try:
    s.sendall(head)
    left = n
    while left > 0:
        k = min(left, len(block))
        s.sendall(block[:k])
        left -= k
    data = b""
    while b"\r\n" not in data:
        got = s.recv(65536)
        if not got:
            break
        data += got
except (ConnectionResetError, BrokenPipeError):
    print("reset")
    sys.exit(0)
line = data.split(b"\r\n", 1)[0].split()
print(line[1].decode() if len(line) >= 2 else "none")
