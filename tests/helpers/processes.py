"""Processes and ports of the tests: free UDP ports on 127.0.0.1 and a bounded stop of a child process."""

import socket


def free_ports(n):
    """n UDP ports free on 127.0.0.1 at the time of the call."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def stop(proc):
    """Stop a child process by its PID if it is still running (bounded in time)."""
    if proc.poll() is None:
        proc.kill()
        proc.wait(timeout=10)
