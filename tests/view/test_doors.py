"""The view's doors with a plain HTTP client: no data without the token, a foreign Host or Origin
refused (also on /ws), 4xx and never 500 on bad requests, no traceback on the terminal, and the
header timeout that ends a slow client."""

import asyncio
import json
import re
import socket
import subprocess
import urllib.request

import aiohttp
import pytest

from tsotan_view import doors as doors_module
from tsotan_view.doors import Doors, derived_token, view_tokens
from tsotan_view.model import MissionView
from tsotan_view.server import LiveSource, bound_port, serve

from launching import REPO, TSOTAN, python_env, wait_for_line

READ, WRITE = "r" * 36, "w" * 36
ROUTES = ["/", "/static/view.js", "/api/state", "/api/mission", "/api/tasks", "/api/robots",
          "/api/openapi.json", "/api/events"]


async def _served(**doors):
    source = LiveSource(MissionView("m"))
    runner = await serve(source, "127.0.0.1", 0, Doors.for_host(READ, WRITE, "127.0.0.1", **doors))
    return runner, f"http://127.0.0.1:{bound_port(runner)}"


async def test_no_route_answers_without_the_token():
    runner, base = await _served()
    try:
        async with aiohttp.ClientSession() as client:
            for route in ROUTES:
                async with client.get(base + route) as response:
                    assert response.status == 401, route
                async with client.get(base + route, headers={"Authorization": "Bearer wrong"}) as response:
                    assert response.status == 401, route
            with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
                await client.ws_connect(f"{base}/ws")
            assert refused.value.status == 401
            async with client.get(f"{base}/api/mission", headers={"Authorization": f"Bearer {READ}"}) as response:
                assert response.status == 200 and (await response.json())["can_write"] is False
    finally:
        await runner.cleanup()


async def test_the_page_opened_with_its_token_sets_a_same_site_cookie_its_requests_carry():
    runner, base = await _served()
    try:
        # unsafe: aiohttp's jar (unlike a browser) keeps no cookie of an IP address otherwise.
        async with aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) as client:
            async with client.get(f"{base}/?token={READ}") as response:
                assert response.status == 200
                cookie = response.headers["Set-Cookie"]
                assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
            async with client.get(f"{base}/api/state") as response:     # the cookie alone
                assert response.status == 200
            socket_ = await client.ws_connect(f"{base}/ws")
            await socket_.close()
    finally:
        await runner.cleanup()


async def test_a_foreign_host_or_origin_is_refused_even_with_the_token():
    runner, base = await _served(allowed=("console.example",))
    auth = {"Authorization": f"Bearer {READ}"}
    try:
        async with aiohttp.ClientSession(headers=auth) as client:
            async with client.get(f"{base}/api/state", headers={"Host": "attacker.example"}) as response:
                assert response.status == 421          # DNS rebinding: the page names its own host
            async with client.get(f"{base}/api/state", headers={"Host": "console.example:8470"}) as response:
                assert response.status == 200          # a configured name
            async with client.get(f"{base}/api/state", headers={"Host": "[::1]:8470"}) as response:
                assert response.status == 200
            for origin in ("http://attacker.example", "null", "http://127.0.0.1.attacker.example:80"):
                async with client.get(f"{base}/api/state", headers={"Origin": origin}) as response:
                    assert response.status == 403, origin
                with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
                    await client.ws_connect(f"{base}/ws", origin=origin)
                assert refused.value.status == 403
            port = base.rsplit(":", 1)[1]
            async with client.get(f"{base}/api/state", headers={"Origin": f"http://127.0.0.1:{port}"}) as response:
                assert response.status == 200      # its own origin
            async with client.get(f"{base}/api/state", headers={"Origin": "http://127.0.0.1:1"}) as response:
                assert response.status == 403      # another port is another origin
            async with client.get(f"{base}/api/state", headers={"Sec-Fetch-Site": "same-site"}) as response:
                assert response.status == 403      # another page of this machine embedding the data
    finally:
        await runner.cleanup()


async def test_writing_needs_the_write_token():
    runner, base = await _served()
    try:
        async with aiohttp.ClientSession() as client:
            body = json.dumps({"x": 1, "y": 1})
            async with client.post(f"{base}/api/tasks", data=body,
                                   headers={"Authorization": f"Bearer {READ}"}) as response:
                assert response.status == 403
            async with client.delete(f"{base}/api/tasks/a", headers={"Authorization": f"Bearer {READ}"}) as response:
                assert response.status == 403
            async with client.post(f"{base}/api/tasks", data=body,
                                   headers={"Authorization": f"Bearer {WRITE}"}) as response:
                assert response.status == 503     # a console without the submitter's credential
    finally:
        await runner.cleanup()


def _raw(port: int, data: bytes, timeout: float = 5.0) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as connection:
        connection.sendall(data)
        chunks = []
        try:
            while True:
                chunk = connection.recv(65536)
                if not chunk:
                    break
                chunks.append(chunk)
                if b"\r\n" in b"".join(chunks):
                    break       # the status line is all this test reads (the connection may stay open)
        except (socket.timeout, ConnectionResetError):
            pass
    return b"".join(chunks)


def _status(answer: bytes) -> int | None:
    match = re.match(rb"HTTP/1\.[01] (\d{3})", answer)
    return int(match.group(1)) if match else None


BAD_REQUESTS = [
    b"GARBAGE\r\n\r\n",
    b"GET /static/%ff%fe HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
    b"GET /static/..%2f..%2fserver.py HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
    b"GET /%00 HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
    b"GET /api/tasks?state=%zz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
    b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Long: " + b"a" * 20000 + b"\r\n\r\n",
    b"GET / HTTP/9.9\r\nHost: 127.0.0.1\r\n\r\n",
    b"POST /api/tasks HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: -5\r\n\r\n",
    b"POST /api/tasks HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n",
    b"GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\r\n",
    b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03" + b"\x00" * 40,       # a TLS hello on the HTTP port
]


def test_bad_requests_get_4xx_never_500_and_no_traceback(tmp_path):
    example = REPO / "examples" / "result-small.json"
    process = subprocess.Popen([*TSOTAN, "view", str(example), "--port", "0"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, cwd=REPO, env=python_env())
    try:
        printed = wait_for_line(process.stdout, "tsotan view: http", 30)[-1]
        url = re.search(r"(http://\S+)", printed).group(1)
        port, token = int(re.search(r":(\d+)/", url).group(1)), url.split("token=")[1]
        statuses = []
        for request in BAD_REQUESTS:
            statuses.append(_status(_raw(port, request)))
            with_token = request.replace(b" HTTP/1.1\r\n", f"?token={token} HTTP/1.1\r\n".encode(), 1)
            statuses.append(_status(_raw(port, with_token)))
        assert all(status is None or 400 <= status < 500 for status in statuses), statuses
        with urllib.request.urlopen(url.replace("/?", "/api/state?"), timeout=10) as response:
            assert response.status == 200     # still serving
    finally:
        process.terminate()
        _, stderr = process.communicate(timeout=10)
    assert "Traceback" not in stderr and 'File "' not in stderr, stderr
    # One line per refused request at most (aiohttp's own messages span several).
    assert len(stderr.strip().splitlines()) <= len(statuses), stderr


async def test_a_client_that_trickles_its_headers_is_cut_off(monkeypatch):
    monkeypatch.setattr(doors_module, "HEADER_TIMEOUT_S", 0.5)
    runner, base = await _served()
    port = int(base.rsplit(":", 1)[1])
    try:
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        writer.write(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        await writer.drain()
        closed = await asyncio.wait_for(reader.read(), timeout=10)     # ends when the server closes
        assert closed == b""
        writer.close()
    finally:
        await runner.cleanup()


def test_tokens_come_from_the_credential_files(tmp_path):
    viewer, submitter = tmp_path / "v.json5", tmp_path / "s.json5"
    for path, secret in ((viewer, "vsecret"), (submitter, "ssecret")):
        path.write_text(json.dumps({"transport": {"auth": {"usrpwd": {"user": "u", "password": secret}}}}))
    read, write = view_tokens("m1", viewer, submitter)
    assert read == derived_token("vsecret", "m1", "read") and write == derived_token("ssecret", "m1", "write")
    assert read != derived_token("vsecret", "m2", "read")        # per mission
    assert view_tokens("m1", None, None)[1] is None                # read-only without the submitter
    assert view_tokens("m1", None, None)[0] != view_tokens("m1", None, None)[0]   # random without a file
