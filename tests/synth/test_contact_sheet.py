"""The motion corpus report's contact sheet shows starts from near to far and many objects."""

from goalgrasp.synth.corpus_motions import contact_sheet_picks


def _records(n: int, objects: int) -> list[dict]:
    return [{"index": i, "object": f"object{i % objects}",
             "metrics": {"distance": 0.5 + 2.5 * ((7 * i) % n) / (n - 1)}} for i in range(n)]


def test_picks_spread_over_the_start_distances_and_objects():
    picks = contact_sheet_picks(_records(200, 6))
    distances = [r["metrics"]["distance"] for r in picks]
    assert len(picks) == 12 and distances == sorted(distances)
    assert distances[0] < 0.6 and distances[-1] > 2.9           # the nearest and the farthest
    assert max(b - a for a, b in zip(distances, distances[1:], strict=False)) < 0.4
    assert len({r["object"] for r in picks}) == 6                # every object shown
    assert len({r["index"] for r in picks}) == 12                # no record twice


def test_few_records_are_all_shown():
    records = _records(5, 2)
    assert sorted(r["index"] for r in contact_sheet_picks(records)) == [0, 1, 2, 3, 4]
    no_distance = [{"index": 0, "metrics": {}}]
    assert contact_sheet_picks(no_distance) == no_distance


def test_realism_sample_spreads_over_the_whole_run():
    from goalgrasp.synth.corpus_motions import spread

    items = list(range(1000))
    picked = spread(items, 5)
    assert picked == [0, 250, 500, 749, 999]
    assert spread(items[:3], 5) == [0, 1, 2]
    assert len(set(spread(items, 200))) == 200
