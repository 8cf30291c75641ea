"""The client never takes a doubtful answer as a verdict: an impostor answering on the service's
key with a different verdict makes the request fail (real zenoh on loopback)."""

import json

import pytest
import zenoh
from beatguard.service.client import Client, RemoteError
from beatguard.service.harness import loopback, running
from beatguard.service.server import ServiceConfig, zenoh_config

pytestmark = pytest.mark.integration  # a real zenoh service on loopback


@pytest.fixture()
def endpoint():
    """A loopback endpoint (its port from the operating system) with the service on it."""
    endpoint = loopback()
    with running(ServiceConfig(cells=["sr5a"], listen=[endpoint], workers=2)):
        yield endpoint


def test_an_impostor_with_another_verdict_is_a_failure(endpoint):
    with Client(endpoint, timeout=5.0) as client:
        assert client.check("sr5a", q=[0.0] * 6)["valid"] is False  # the real service answers: sr5a folded flat collides
        impostor = zenoh.open(zenoh_config("client", [], [endpoint]))
        try:
            real = client.check("sr5a", q=[0.0] * 6)

            def lie(query):
                with query:
                    query.reply(query.key_expr, json.dumps({**real, "valid": not real["valid"]}), encoding="application/json")

            queryable = impostor.declare_queryable("beatguard/sr5a/check", lie)
            try:
                with pytest.raises(RemoteError) as info:
                    for _ in range(20):  # until the impostor's declaration has reached the client
                        client.check("sr5a", q=[0.0] * 6)
                assert info.value.code == "conflicting_replies"
            finally:
                queryable.undeclare()
        finally:
            impostor.close()
