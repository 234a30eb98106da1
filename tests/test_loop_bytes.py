"""The re-layout (issue 11) changed no byte on the loop: lockstep runs pinned to the old code.

Each case is a 2 s lockstep run through the launcher (four ``python -m`` processes). Its loop
topics' CDR bytes, read back with the ``mcap`` library (independent of the project's reader), are
hashed per topic in recording order and compared with the digests that the code *before* the
re-layout produced for the same command line (commit d8cea02, measured 2026-12-15 with
``tests/test_loop_bytes.py``'s :func:`loop_digest` on bags written by that commit). ``/diagnostics``
is left out: it carries wall-clock figures.

A deliberate change of loop behaviour (a new default, a changed law) changes these digests: then
re-pin them in the same commit and say why.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]

LOOP_TOPICS = ('/clock', '/joint_states', '/joint_states/delayed', '/joint_command', '/reference')

#: name -> (run options, {topic: (count, sha256 of the concatenated CDR payloads)})
PINNED: dict[str, tuple[list[str], dict[str, tuple[int, str]]]] = {
    'default': (['--duration', '2'], {
        '/clock': (2001, '9d3f66567128ed75e24c5a665bacecfce3384578ca09180b04cd27aa68db0a71'),
        '/joint_states': (2001, '81e19a739174b99a7e0acc9afa989f6173d57e33c45bd360511cea3aca3ebce4'),
        '/joint_states/delayed':
            (2001, '1365a7f7eb11596a4e74cfd01bd41232f8505626ae5f728a7e3672a4e2e23bf6'),
        '/joint_command': (2001, '4c3d707acbec436c39505a4b1960e5b37356c592fb851cc9fd34e37753ef92aa'),
        '/reference': (2001, 'b875ed0522a2285f2065a444869096904e388d43a45110259aec98c18926338a'),
    }),
    'predictor': (['--duration', '2', '--controller', 'predictor', '--delay', '0.43'], {
        '/clock': (2001, '9d3f66567128ed75e24c5a665bacecfce3384578ca09180b04cd27aa68db0a71'),
        '/joint_states': (2001, '6276bff06d26136594e5ecdbd4f597c2b824b8f1a89a2e4f5aaee69e1a9a3059'),
        '/joint_states/delayed':
            (2001, '3bd7ca29d0077ef402953ff8208ce4ed8d60b30e9b75f6000ddf11b17245cade'),
        '/joint_command': (2001, 'ba84f65a31666fdb55447b98a3dcb9aa1f2c472a65aa2b3ef04c9315eb85c268'),
        '/reference': (2001, 'b875ed0522a2285f2065a444869096904e388d43a45110259aec98c18926338a'),
    }),
    'delay_based': (['--duration', '2', '--model', 'motor_joints', '--controller', 'delay_based'], {
        '/clock': (2001, '9d3f66567128ed75e24c5a665bacecfce3384578ca09180b04cd27aa68db0a71'),
        '/joint_states': (2001, '5569c4cbf94a7e897b4be4cfa8bb58e2b02be33e0ffde0ca84ccf5897d140616'),
        '/joint_states/delayed':
            (2001, '942817b2f2ee904afcc4fc4b8e7afd1ac5f360bbf6188833fb0cd5a2b2f7e420'),
        '/joint_command': (2001, '6a30c910954269ccdd2fa0e8c4f6ddf1b3e303e70a1fa8efe43367d530f2b031'),
        '/reference': (2001, 'b30cbbb1014e62c1ae60a651c3e0ce4b9447434100cc794eb4cff8c30a1d6bef'),
    }),
    'pd': (['--duration', '2', '--model', 'motor_joints', '--controller', 'pd'], {
        '/clock': (2001, '9d3f66567128ed75e24c5a665bacecfce3384578ca09180b04cd27aa68db0a71'),
        '/joint_states': (2001, '63758c55c2cad2c090222dc6f2d95627c8e0fd5dcd6f9ba5be2172b7cf996a9c'),
        '/joint_states/delayed':
            (2001, '7a3104c5573475bc6fd3255ca9a3ed9ac79f8e30ef1e337d11fa74708cd757b3'),
        '/joint_command': (2001, 'd8e6df5a23967bc0de7fb45d6f3c97720721ceab1fcc981d4a62e61baf384a17'),
        '/reference': (2001, 'b30cbbb1014e62c1ae60a651c3e0ce4b9447434100cc794eb4cff8c30a1d6bef'),
    }),
    'jitter': (['--duration', '2', '--channel', 'uniform', '--jitter', '0.02', '--dropout',
                'bernoulli', '--drop-probability', '0.1', '--seed', '7'], {
        '/clock': (2001, '9d3f66567128ed75e24c5a665bacecfce3384578ca09180b04cd27aa68db0a71'),
        '/joint_states': (2001, 'd63cc1db08444545eb770e0e886f9bde582bb8727d84319743181d46b2e72553'),
        '/joint_states/delayed':
            (2001, '68ff9e3d8a660639839dee8d6f5dafeaab6975085688dc1c0fe15fd6fa0a8f3b'),
        '/joint_command': (2001, 'cf30604b03416fb5ffbac1aab39fb12d4da868a50215323ce877a1beb84f9f35'),
        '/reference': (2001, 'b875ed0522a2285f2065a444869096904e388d43a45110259aec98c18926338a'),
    }),
}


def loop_digest(bag: Path) -> dict[str, tuple[int, str]]:
    """Per loop topic: (message count, SHA-256 of its CDR payloads in recording order)."""
    hashes = {topic: hashlib.sha256() for topic in LOOP_TOPICS}
    counts = dict.fromkeys(LOOP_TOPICS, 0)
    for file in sorted(bag.glob('*.mcap')):
        with file.open('rb') as stream:
            for _, channel, message in make_reader(stream).iter_messages(
                    topics=list(LOOP_TOPICS), log_time_order=False):
                hashes[channel.topic].update(message.data)
                counts[channel.topic] += 1
    return {topic: (counts[topic], hashes[topic].hexdigest()) for topic in LOOP_TOPICS}


@pytest.mark.parametrize('case', sorted(PINNED))
def test_loop_bytes_equal_the_code_before_the_relayout(case: str, tmp_path: Path) -> None:
    options, pinned = PINNED[case]
    bag = tmp_path / case
    proc = subprocess.run(
        [sys.executable, '-m', 'delay_tools', 'run', *options, '--out', str(bag),
         '--no-analysis', '--json'], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert loop_digest(bag) == pinned
