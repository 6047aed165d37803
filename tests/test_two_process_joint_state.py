"""Two nodes in two processes exchange JointState on joint_states over real DDS (network rule)."""
import sys
from pathlib import Path

from tentacle_msgs_py.testing import read_jsonl, wait_for

NODES = Path(__file__).parent / "nodes"




def test_joint_state_crosses_processes(launch, ros_env, tmp_path):
    assert ros_env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    out = tmp_path / "heard.jsonl"
    listener = launch([sys.executable, str(NODES / "js_listener.py"), str(out)], name="listener")
    talker = launch([sys.executable, str(NODES / "js_talker.py")], name="talker")
    assert wait_for(lambda: len(read_jsonl(out)) >= 50, timeout=30), (
        f"listener heard {len(read_jsonl(out))} messages\n{talker.tail()}\n{listener.tail()}"
    )
    assert talker.alive() and listener.alive()
    # SIGINT stops both cleanly (exit 0) through their own handlers
    assert talker.stop() == 0
    assert listener.stop() == 0
    msgs = read_jsonl(out)
    seqs = [round(m["position"][0]) for m in msgs]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    for m in msgs:
        seq = round(m["position"][0])
        assert m["stamp"] == seq * 1_000_000
        assert m["position"] == [seq + i / 10 for i in range(4)]
