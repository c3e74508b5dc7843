"""Random and mutated payloads at every subscribed key of every service: no service dies,
and every payload that the codec refuses is counted as rejected in the service's status."""

import time
from collections import Counter

import msgpack
import pytest
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import VEHICLE, Listener, free_port, wait_alive
from helpers import samples
from sonarnav.schemas import DecodeError, decode, encode
from sonarnav.schemas import keys as K
from sonarnav.services.shell.registry import SERVICES, service_class

pytestmark = pytest.mark.integration

SUBSCRIBED = sorted({s for n in SERVICES for s in service_class(n).subscribes} | {"sim/clock"})
SAMPLES = samples()
SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-2 ** 40, 2 ** 40), st.floats(allow_nan=True),
                    st.text(max_size=8), st.binary(max_size=16), st.lists(st.integers(-2 ** 40, 2 ** 40), max_size=3))


def mutated(suffix: str):
    """A valid message of the key's type with one field replaced, added or removed."""
    base = msgpack.unpackb(encode(SAMPLES[K.TOPICS[suffix].message.__name__]), raw=False)

    @st.composite
    def strategy(draw):
        d = dict(base)
        key = draw(st.sampled_from(sorted(d) + ["extra_field"]))
        if draw(st.booleans()) and key in d:
            del d[key]
        else:
            d[key] = draw(SCALARS)
        return msgpack.packb(d, use_bin_type=True)

    return strategy()


PAYLOADS = st.tuples(st.sampled_from(SUBSCRIBED), st.data())


@pytest.fixture(scope="module")
def everything(tmp_path_factory):
    from conftest import Cluster

    c = Cluster(tmp_path_factory.mktemp("fuzz"))
    c.start_router()
    own = {"monitor": {"recording_path": str(c.tmp / "fuzz.rrd")},
           # the adapters with no instrument there: a device that is not plugged in, a port on loopback
           "gps": {"link": {"kind": "serial", "device": str(c.tmp / "no-gps")}},
           "heading": {"link": {"kind": "udp", "listen": f"127.0.0.1:{free_port()}"}}}
    for name in SERVICES:
        c.start_service(name, own.get(name), clock="wall")
    with c.session() as s:
        wait_alive(s, set(SERVICES))
        # BLOCK: a payload dropped on a busy machine would be a count that never arrives
        pubs = {suffix: s.declare_publisher(K.key(VEHICLE, suffix), congestion_control=zenoh.CongestionControl.BLOCK)
                for suffix in SUBSCRIBED}
        statuses = {n: Listener(s, f"status/{n}") for n in SERVICES}
        yield c, s, pubs, statuses
    c.stop_all()
    assert all(p.returncode == 0 for p in c.procs.values()), {n: p.returncode for n, p in c.procs.items()}


def test_fuzz_every_subscribed_key(everything):
    c, s, pubs, statuses = everything
    refused = Counter()

    @settings(max_examples=400, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
    @given(PAYLOADS)
    def send(args):
        suffix, data = args
        payload = data.draw(st.one_of(st.binary(max_size=200), mutated(suffix)))
        try:
            decode(K.TOPICS[suffix].message, payload)
        except DecodeError:
            refused[suffix] += 1
        pubs[suffix].put(payload)
        time.sleep(0.002)

    send()
    sent_by = time.time()
    assert sum(refused.values()) > 300
    for name in SERVICES:
        assert c.procs[name].poll() is None, f"{name} died:\n{c.log(name)}"
    for name in SERVICES:
        cls = service_class(name)
        keys = [k for k in cls.subscribes if k in refused]
        # a status from after the last payload: the monitor may still be recording its backlog
        _, st_msg = statuses[name].wait_for(lambda m: m.stamp_s > sent_by + 0.2, timeout=30.0)
        for k in keys:
            assert st_msg.rejected.get(k, 0) == refused[k], (name, k, st_msg.rejected.get(k), refused[k])
