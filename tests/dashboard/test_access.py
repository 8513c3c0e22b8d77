"""Who may use the dashboard: hand-made headers against the rules of parcelorient.dashboard.access."""

import pytest

from parcelorient.dashboard.access import Access, is_loopback

LOCAL = Access("token-1234", loopback=True)
OPEN = Access("token-1234", loopback=False, allowed_hosts=("line3.example",))


@pytest.mark.parametrize("host, loopback", [("127.0.0.1", True), ("127.3.2.1", True), ("::1", True),
                                            ("localhost", True), ("0.0.0.0", False), ("192.168.1.20", False),
                                            ("::", False), ("line3", False)])
def test_loopback_addresses(host, loopback):
    assert is_loopback(host) is loopback


def test_a_token_is_made_when_none_is_given_and_differs_each_time():
    a, b = Access.for_server("0.0.0.0"), Access.for_server("0.0.0.0")
    assert len(a.token) >= 20 and a.token != b.token and not a.loopback
    assert Access.for_server("127.0.0.1", "given-token").token == "given-token"


@pytest.mark.parametrize("headers, token, changes, expected", [
    ({"host": "127.0.0.1:8000"}, None, False, None),  # loopback: reading needs no token
    ({"host": "localhost:8000"}, None, True, 401),  # ... changing does
    ({"host": "localhost:8000", "authorization": "Bearer token-1234"}, None, True, None),
    ({"host": "localhost:8000"}, "token-1234", True, None),
    ({"host": "localhost:8000"}, "token-12345", True, 401),
    ({"host": "evil.example:8000"}, "token-1234", False, 400),  # DNS rebinding: a name that is not ours
    ({"host": "127.0.0.1:8000", "origin": "http://evil.example"}, "token-1234", True, 403),
    ({"host": "127.0.0.1:8000", "origin": "http://127.0.0.1:8000"}, "token-1234", True, None),
    ({"host": "127.0.0.1:8000", "origin": "http://127.0.0.1:9000"}, None, False, 403),  # another port, another origin
])
def test_loopback_rules(headers, token, changes, expected):
    refused = LOCAL.refusal(headers, token, changes)
    assert (None if refused is None else refused[0]) == expected


@pytest.mark.parametrize("headers, token, expected", [
    ({"host": "192.168.1.20:8000"}, None, 401),  # bound elsewhere than loopback: even reading needs the token
    ({"host": "192.168.1.20:8000"}, "token-1234", None),
    ({"host": "[fe80::1]:8000", "authorization": "Bearer token-1234"}, None, None),
    ({"host": "line3.example:8000"}, "token-1234", None),  # a configured name
    ({"host": "line4.example:8000"}, "token-1234", 400),
    ({}, "token-1234", 400),  # no Host header at all
])
def test_rules_off_loopback(headers, token, expected):
    refused = OPEN.refusal(headers, token)
    assert (None if refused is None else refused[0]) == expected
