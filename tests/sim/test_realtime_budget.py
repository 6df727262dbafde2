"""The real-time speed assignment's work limits in the ITT loop (issue 14): a deterministic node
limit on its HiGHS MIPs, and the search over every berth order skipped while it keeps failing."""

from __future__ import annotations

from types import SimpleNamespace

import waterborne.schedule.speed_assignment as sa
from waterborne.sim.itt import FREE_ORDER_RETRY_CALLS, REALTIME_NODE_LIMIT, ITTController


def test_search_over_every_order_is_retried_every_few_calls_while_it_fails(monkeypatch):
    """After a call in which every order was tried and the windows still had to go, the next
    FREE_ORDER_RETRY_CALLS - 1 calls skip that search; the one after tries it again; a call whose
    hinted orders keep the windows (no relaxation) ends the skipping at once. Every call gets
    the node limit."""
    asked = []
    answers = []

    def fake(inst, routes, states, **kw):
        asked.append((kw["free_orders"], kw["node_limit"]))
        relaxed = answers.pop(0)
        if relaxed == ("order_hint", "windows") and not kw["free_orders"]:
            relaxed = ("order_hint_skipped", "windows")
        return SimpleNamespace(relaxed=relaxed)

    monkeypatch.setattr(sa, "assign_speeds", fake)
    me = SimpleNamespace(scn=SimpleNamespace(scheduling=SimpleNamespace(realtime_order_window_s=None)),
                         current=None, _free_order_skip=0)
    call = lambda: ITTController._assign_speeds(me, None, [], [])  # noqa: E731
    n = FREE_ORDER_RETRY_CALLS
    answers += [("order_hint", "windows")] * (n + 1)
    for _ in range(n + 1):
        call()
    assert [free for free, _ in asked] == [True] + [False] * (n - 1) + [True]
    assert all(limit == REALTIME_NODE_LIMIT for _, limit in asked)
    # the hinted orders keep the windows again: the next call searches freely at once
    asked.clear()
    answers += [(), ("order_hint", "windows")]
    call()
    call()
    assert [free for free, _ in asked] == [False, True]
    # a free search that keeps the windows ("order_hint" alone) does not start a skip
    asked.clear()
    answers += [("order_hint",), ("order_hint",)]
    me._free_order_skip = 0
    call()
    call()
    assert [free for free, _ in asked] == [True, True]
