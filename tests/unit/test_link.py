"""The link model (swarm/protocol/link.py): its counts match its parameters, it is seeded, FIFO,
and refuses what is out of range with the key and the range."""

import itertools
import math

import pytest

from swarm.protocol.link import MAX_QUEUE_S, PRESETS, LinkConfig, Links, LinkSpec, parse_link
from swarm.scenario.config import Scenario, load_scenario
from swarm.scenario.streams import Streams

N = 20_000
DT = 0.05


def within_binomial(k: int, n: int, p: float, sigmas: float = 4.5) -> bool:
    return abs(k - n * p) <= sigmas * math.sqrt(n * p * (1 - p)) + 1


def stream(links: Links, kind: str = "state", sender: str = "r001", receiver: str = "r002"):
    """Arrival delays of N messages sent every DT on one channel (None: lost)."""
    out = []
    for i in range(N):
        at = links.send(kind, sender, receiver, i * DT)
        out.append(None if at is None else at - i * DT)
    return out


def test_loss_and_delay_match_their_parameters():
    config = parse_link({"state": {"delay_ms": 100, "jitter_ms": 30, "loss": 0.1}})
    links = Links(config, Streams(7).rng, late_after=0.15)
    delays = stream(links)
    got = [d for d in delays if d is not None]
    counts = links.report()["counts"]["state"]
    assert counts["sent"] == N and counts["delivered"] == len(got)
    assert counts["lost"] == N - len(got) and within_binomial(counts["lost"], N, 0.1)
    assert min(got) >= 0.07 - 1e-12 and max(got) <= 0.13 + 1e-12  # 100 ± 30 ms, uniform
    assert abs(sum(got) / len(got) - 0.1) < 0.002
    # Uniform: a quarter of the delays in each quarter of the band.
    quarter = sum(1 for d in got if d < 0.085)
    assert within_binomial(quarter, len(got), 0.25)
    assert counts["late"] == 0 and counts["outage"] == counts["queue"] == 0


def test_late_counts_what_arrives_older_than_the_limit():
    links = Links(parse_link({"state": {"delay_ms": 150, "jitter_ms": 50}}), Streams(3).rng, 0.15)
    delays = stream(links)
    late = sum(1 for d in delays if d is not None and d > 0.15)
    assert links.counts["state"].late == late and within_binomial(late, N, 0.5)


def test_outages_take_their_share_of_the_time():
    """Radios out for 2 s every 30 s on average: about 2/32 of one radio's time, and a message
    between two robots is lost when either radio is out; the wired world's radio never is."""
    config = parse_link({"outage_every_s": 30.0, "outage_s": 2.0})
    links = Links(config, Streams(5).rng, 0.15)
    sent = 100_000
    to_world = sum(links.send("state", "r001", "world", i * DT) is None for i in range(sent))
    share = to_world / sent
    assert 0.03 < share < 0.10, share  # 6.25 %, over ~160 outages of random length
    # Outages come in bursts: losses are runs of about outage_s / DT messages.
    links2 = Links(config, Streams(5).rng, 0.15)
    lost = [links2.send("state", "r001", "world", i * DT) is None for i in range(sent)]
    runs = sum(1 for a, b in itertools.pairwise(lost) if b and not a)
    assert to_world / runs > 10  # mean run length in messages, far above 1 for independent loss
    both = Links(config, Streams(5).rng, 0.15)
    pair = sum(both.send("state", "r001", "r002", i * DT) is None for i in range(sent)) / sent
    assert pair > share  # two radios, each with its own outages


def test_same_seed_same_fates_and_channels_do_not_share_draws():
    config = PRESETS["wifi-busy"]
    a, b = Links(config, Streams(11).rng, 0.15), Links(config, Streams(11).rng, 0.15)
    assert stream(a) == stream(b)
    c = Links(config, Streams(12).rng, 0.15)
    assert stream(c) != stream(Links(config, Streams(11).rng, 0.15))
    # One channel's fates do not depend on traffic on another.
    d = Links(config, Streams(11).rng, 0.15)
    for i in range(500):
        d.send("state", "r003", "r002", i * DT)
    assert stream(d) == stream(Links(config, Streams(11).rng, 0.15))


def test_a_channel_is_fifo():
    links = Links(parse_link({"state": {"delay_ms": 50, "jitter_ms": 50}}), Streams(1).rng, 0.15)
    arrivals = [links.send("state", "r001", "r002", i * 0.01) for i in range(5000)]
    assert all(b >= a for a, b in itertools.pairwise(arrivals))


def test_a_bandwidth_cap_queues_then_drops():
    """1000-byte messages at 80 kbit/s take 0.1 s each; sent every 0.05 s, the queue grows
    until a message would wait more than MAX_QUEUE_S, and those are dropped: what arrives is
    the radio's capacity."""
    links = Links(parse_link({"state": {"bandwidth_kbps": 80}}), Streams(1).rng, 0.15)
    arrivals = [links.send("state", "r001", "r002", i * DT, size=1000) for i in range(400)]
    got = [a for a in arrivals if a is not None]
    assert arrivals[0] == pytest.approx(0.1)
    assert links.counts["state"].queue == 400 - len(got) > 0
    span = 400 * DT
    assert len(got) == pytest.approx(span / 0.1 + MAX_QUEUE_S / 0.1, abs=3)
    assert max(a - i * DT for i, a in enumerate(arrivals) if a is not None) <= MAX_QUEUE_S + 0.11


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({"state": {"loss": 1.0}}, r"link.state.loss must be in \[0, 1\), got 1.0"),
        ({"sensors": {"delay_ms": -5}}, r"link.sensors.delay_ms must be in \[0, 10000\] ms"),
        ({"task": {"jitter_ms": math.nan}}, r"link.task.jitter_ms must be in"),
        ({"command": {"bandwidth_kbps": -1}}, r"link.command.bandwidth_kbps must be in >= 0"),
        ({"outage_every_s": 30.0}, r"outage_every_s and outage_s go together"),
        ({"outage_s": -1.0, "outage_every_s": 3.0}, r"link.outage_s must be a number of seconds"),
        ({"preset": "lan"}, r"link.preset must be one of off, wifi-lab, wifi-busy, wifi-bad"),
        ({"state": {"delay": 5}}, r"unknown field `delay`"),
        ({"state": 5}, r"link.state must be a table"),
        (3, r"link must be a preset name or a table"),
    ],
)
def test_out_of_range_values_are_refused_with_the_key_and_range(raw, message):
    with pytest.raises(ValueError, match=message):
        parse_link(raw)
    with pytest.raises(ValueError, match="scenario: link"):
        Scenario(link=raw)


def test_presets_and_overrides():
    lab = parse_link("wifi-lab")
    assert lab.state == LinkSpec(20.0, 10.0, 0.005) == lab.sensors == lab.task
    assert lab.command.clean  # motor commands stay on board
    assert parse_link("off").clean and parse_link("off") == LinkConfig()
    busy = parse_link({"preset": "wifi-busy", "state": {"loss": 0.2}})
    assert busy.state == LinkSpec(100.0, 30.0, 0.2) and busy.sensors.loss == 0.1
    bad = parse_link("wifi-bad")
    assert (bad.outage_every_s, bad.outage_s) == (30.0, 2.0) and bad.state.loss == 0.3


def test_a_scenario_file_with_a_bad_link_names_the_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('robots = 5\n[link]\npreset = "wifi-lab"\nstate = { loss = 2.0 }\n')
    with pytest.raises(ValueError, match=r"s.toml: scenario: link.state.loss must be in"):
        load_scenario(path)
    path.write_text('robots = 5\n[link]\npreset = "wifi-busy"\nstate = { delay_ms = 50 }\n')
    assert load_scenario(path).link_config().state.delay_ms == 50


# --- the impairment relay's core (swarm/protocol/relay.py) ----------------------------------


def test_the_relay_delays_each_chunk_within_its_jitter_and_in_order():
    from swarm.protocol.relay import StreamDelay

    delay = StreamDelay(LinkSpec(50.0, 20.0), 0.0, 0.0, Streams(3).rng("relay", "up", "1"))
    times = [0.1 * k for k in range(2000)]  # sparser than the jitter: order rarely binds
    out = [delay.release(t) for t in times]
    assert all(b >= a for a, b in itertools.pairwise(out))  # a TCP stream stays in order
    waits = [o - t for o, t in zip(out, times, strict=True)]
    assert 0.030 - 1e-9 <= min(waits) and max(waits) <= 0.070 + 1e-9
    assert abs(sum(waits) / len(waits) - 0.050) < 0.005
    again = StreamDelay(LinkSpec(50.0, 20.0), 0.0, 0.0, Streams(3).rng("relay", "up", "1"))
    assert [again.release(t) for t in times] == out  # same seed, same delays
    dense = StreamDelay(LinkSpec(50.0, 20.0), 0.0, 0.0, Streams(3).rng("relay", "up", "1"))
    burst = [dense.release(0.001 * k) for k in range(2000)]  # denser: order binds, in bounds
    assert all(b >= a for a, b in itertools.pairwise(burst))
    assert max(b - 0.001 * k for k, b in enumerate(burst)) <= 0.070 + 1e-9


def test_the_relay_holds_through_an_outage_and_loses_nothing():
    from swarm.protocol.relay import StreamDelay

    delay = StreamDelay(LinkSpec(), 10.0, 2.0, Streams(4).rng("relay", "up", "1"))
    times = [0.01 * k for k in range(60_000)]  # ten minutes, a chunk every 10 ms
    out = [delay.release(t) for t in times]
    held = [o - t for o, t in zip(out, times, strict=True) if o > t]
    assert delay.held > 0 and delay.chunks == len(times) == len(out)
    share = len(held) / len(times)  # the time out: 2 s in every 12 s on average
    assert 0.08 < share < 0.28, share
    assert max(held) <= 20.0  # no outage of this chain lasts that long in ten minutes


@pytest.mark.parametrize("text", ["7447", "tcp/host", "tcp/:7447", "tcp/h:0", "tcp/h:99999"])
def test_a_bad_relay_endpoint_is_refused(text):
    from swarm.protocol.relay import parse_endpoint

    with pytest.raises(ValueError, match="tcp/HOST:PORT"):
        parse_endpoint(text)
    assert parse_endpoint("tcp/10.0.0.1:7447") == ("10.0.0.1", 7447)
