"""An agent process's shell: one robot's agent (``swarm-twin agent --id 3``), or several in one
OS process (``--ids 1-10``), for swarms larger than the machine's cores can serve one process
each (issue 14, item 4).

Each agent keeps what it has in a process of its own: its own zenoh session, its keys, its
liveliness token and its :class:`~robot_agent.node.AgentNode` loop (a thread here), so the world
and the other agents cannot tell the difference and a deployment does not change. What they
share is the interpreter: one core's worth of Python for all of them, which is the point on a
machine with fewer cores than robots (no process per robot, no zenoh runtime per robot's
process), and the cost on a machine with more.
"""

from __future__ import annotations

import argparse
import logging
import threading

import zenoh

from robot_agent.node import AgentNode
from twin.protocol.args import robot_id, robot_ids, typed
from twin.protocol.transport import add_zenoh_args, config_from_args

log = logging.getLogger("robot_agent.host")

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
JOIN_POLL_S = 0.2  # how often the main thread looks up (Ctrl-C stays responsive)


def run_agent(args: argparse.Namespace) -> int:
    """An agent process: connect (to the default world if nothing else is said), run, close."""
    if not args.connect and not args.listen and not args.config:
        args.connect = [DEFAULT_ENDPOINT]
    ids = args.ids or [args.id]
    if len(ids) > 1:
        if args.listen:
            raise ValueError("--ids: several agents cannot all listen on --listen; use --connect")
        return run_agents(args, ids)
    with zenoh.open(config_from_args(args)) as session:
        node = AgentNode(session, ids[0], run_id=args.run_id, prefix=args.prefix)
        try:
            node.run()
        finally:
            node.close()
    return 0


def run_agents(args: argparse.Namespace, ids: list[int]) -> int:
    """Serve the robots ``ids``, a session and a node each, until every node's run ended (or
    Ctrl-C / SIGTERM, which stops them all)."""
    sessions: list[zenoh.Session] = []
    nodes: list[AgentNode] = []
    threads: list[threading.Thread] = []
    try:
        for r in ids:
            session = zenoh.open(config_from_args(args))
            sessions.append(session)
            nodes.append(AgentNode(session, r, run_id=args.run_id, prefix=args.prefix))
        for node in nodes:
            t = threading.Thread(target=_serve, args=(node,), name=f"agent-{node.robot_id}")
            t.start()
            threads.append(t)
        log.info("hosting the agents of robots %s", ", ".join(map(str, ids)))
        while any(t.is_alive() for t in threads):
            for t in threads:
                t.join(JOIN_POLL_S)
        return 0
    finally:
        stop_agents(nodes, threads)
        for session in sessions:
            session.close()


def stop_agents(nodes: list[AgentNode], threads: list[threading.Thread]) -> None:
    """Stop agent nodes that run in ``threads``, wait for the threads, close the nodes (before
    their sessions close)."""
    for node in nodes:
        node.stop()
    for t in threads:
        t.join(timeout=5.0)
    for node in nodes:
        node.close()


def _serve(node: AgentNode) -> None:
    try:
        node.run()
    except Exception:  # one agent's bug must not take the others down; the world sees it lost
        log.exception("robot %d: the agent stopped", node.robot_id)


def add_agent_args(p: argparse.ArgumentParser) -> None:
    """The flags of one agent process (``swarm-twin agent``, ``python -m robot_agent``)."""
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--id", type=robot_id, help="robot id, 1..N")
    which.add_argument(
        "--ids",
        type=robot_ids,
        metavar="SPEC",
        help="several robots' agents in this one process, each with its own zenoh session, "
        "keys and liveliness token, e.g. 1-10 or 1,3,5-7 (for swarms larger than the "
        "machine's cores; needs --connect, not --listen)",
    )
    p.add_argument(
        "--run-id",
        default="default",
        type=typed("run_id"),
        help="the run to join, as the world names it (default: default)",
    )
    add_zenoh_args(p, "client")
    p.add_argument("--prefix", default=None, help="key-expression prefix (default: swarm/@v1)")
