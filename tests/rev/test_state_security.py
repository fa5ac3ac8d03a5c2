"""REV states never run code: signed bytes, classes on an allow-list, the spec's engine list.

The planted states are built the way an attacker would: a real scene with a PyRunner (or a label that
is Python) saved through RevState and signed with the local key, so only the restore's checks stand
between them and the marker file they write. Each attack is first shown to work on plain YADE.
"""

from __future__ import annotations

import hashlib
import itertools
import stat

import numpy as np
import pytest

from yade_rev import KNOWN_EFFECTS, RevSpec, RevState, SpecError, StateError, omega, restore_gate, scene, yade
from yade_rev.errors import UnsafeStateError, UntrustedStateError
from yade_rev.restore_gate import ALLOWED_CLASSES
from yade_rev.scene import engine_names, engines_for
from yade_rev.signing import key_path
from yade_rev.state import MAGIC, MAGIC_V1

DF = np.array([[-1e-4, 2e-4], [0.0, -3e-4]])
FEW = 30  # loading steps of the short runs


def _planted(rev, edit) -> RevState:
    """The reference scene changed by ``edit(O)``, saved and signed as yade_rev saves every state."""
    rev.restore(rev.reference)
    edit(omega())
    return RevState.from_bytes(rev.save().to_bytes())


def _pyrunner(marker) -> callable:
    def edit(O):
        O.engines = [*O.engines, yade().wrapper.PyRunner(command=f"open({str(marker)!r}, 'w').close()", iterPeriod=1)]

    return edit


def _runs_on_plain_yade(state: RevState, marker) -> bool:
    """Control: plain stringToScene and a few steps (what yade_rev did before) create the marker."""
    O = omega()
    O.stringToScene(state.payload)
    for _ in range(3):
        O.step()
    ran = marker.exists()
    marker.unlink(missing_ok=True)
    O.reset()
    return ran


def test_every_spec_builds_only_allowed_classes():
    for n in range(len(KNOWN_EFFECTS) + 1):
        for effects in itertools.combinations(KNOWN_EFFECTS, n):
            try:
                spec = RevSpec(n_discs=50, effects=effects)
            except SpecError:
                continue  # a combination the spec refuses
            names = {*engine_names(engines_for(spec)), type(scene.make_material(spec, 1e-3, 0.5)).__name__}
            assert names <= ALLOWED_CLASSES, (effects, names - ALLOWED_CLASSES)
    assert "PyRunner" not in ALLOWED_CLASSES


def test_a_planted_pyrunner_never_runs(rev100, tmp_path):
    marker = tmp_path / "pyrunner-ran"
    state = _planted(rev100, _pyrunner(marker))
    assert "PyRunner" in restore_gate.class_inventory(state.payload)
    assert _runs_on_plain_yade(state, marker)
    with pytest.raises(UnsafeStateError, match=r"\['PyRunner'\], classes off the allow-list"):
        rev100.advance(state, DF, n_steps=FEW)
    # trusting the file skips the signature, never the allow-list
    trusted = RevState.from_bytes(state.to_bytes(), trust=True)
    with pytest.raises(UnsafeStateError, match="PyRunner"):
        rev100.restore(trusted)
    assert not marker.exists()
    assert len(omega().bodies) == 0  # nothing of the refused state stayed live


def test_the_engine_list_is_the_specs_whatever_the_file_holds(rev100, tmp_path, monkeypatch):
    """With the byte check out of the way, the rebuilt engine list still drops the PyRunner, and the
    trajectory is bitwise the reference's."""
    marker = tmp_path / "pyrunner-ran"
    state = _planted(rev100, _pyrunner(marker))
    monkeypatch.setattr(restore_gate, "ALLOWED_CLASSES", ALLOWED_CLASSES | {"PyRunner", "PeriodicEngine"})
    rev100.restore(state)
    assert rev100.engine_names() == engine_names(engines_for(rev100.spec))
    planted, _ = rev100.advance(state, DF, n_steps=FEW, keep_state=False)
    clean, _ = rev100.advance(rev100.reference, DF, n_steps=FEW, keep_state=False)
    assert not marker.exists()
    assert np.array_equal(planted.P, clean.P)


def test_no_dem_step_runs_python(rev100, tmp_path):
    """A PyRunner put into the live scene by hand is stopped by the guard on the steps."""
    marker = tmp_path / "pyrunner-ran"
    rev100.restore(rev100.reference)
    _pyrunner(marker)(omega())
    with pytest.raises(UnsafeStateError, match="tried to run Python"):
        rev100.deform(DF, n_steps=FEW)
    assert not marker.exists()


@pytest.mark.parametrize("label", ['x=1;open("{marker}", "w").close();y', "open"])
def test_a_label_that_is_python_never_runs(rev100, tmp_path, label):
    """YADE's stringToScene runs ``__builtins__.<label>=...`` for every engine label: a crafted label
    runs Python during the load itself, before any check of the live scene could."""
    marker = tmp_path / "label-ran"
    label = label.format(marker=marker)

    def edit(O):
        O.engines[-1].label = label

    state = _planted(rev100, edit)
    if label != "open":
        assert _runs_on_plain_yade(state, marker)
    with pytest.raises(UnsafeStateError, match=r"tried to run Python .* while loading"):
        rev100.restore(state)
    assert not marker.exists()
    assert callable(open)  # the builtin is still the builtin


def test_restores_are_bitwise_as_with_the_files_engine_list(rev100):
    """Before this check, restore was a bare stringToScene keeping the file's engines: same P."""
    _, state = rev100.advance(rev100.reference, DF)
    for start in (rev100.reference, state):
        omega().stringToScene(start.payload)
        before = rev100.deform(-DF, n_steps=FEW)
        after, _ = rev100.advance(start, -DF, n_steps=FEW, keep_state=False)
        assert np.array_equal(before.P, after.P) and before.total_steps == after.total_steps


def _unsigned(data: bytes) -> bytes:
    """The same state in the format before signatures (sha256 only)."""
    body = MAGIC_V1 + data[len(MAGIC) : -64]
    return body + hashlib.sha256(body).digest()


def test_unsigned_and_foreign_states_are_refused_unless_trusted(rev100, tmp_path, monkeypatch):
    data = rev100.reference.to_bytes()
    with pytest.raises(UntrustedStateError, match=r"unsigned state .*--trust-states"):
        RevState.from_bytes(_unsigned(data), source="old.state")
    unsigned = tmp_path / "old.state"
    unsigned.write_bytes(_unsigned(data))
    with pytest.raises(UntrustedStateError, match=r"old\.state: unsigned"):
        RevState.load(unsigned)
    assert RevState.load(unsigned, trust=True).payload == rev100.reference.payload

    monkeypatch.setenv("FEMXDEM_CACHE", str(tmp_path / "elsewhere"))
    foreign = rev100.reference.to_bytes()  # signed with another user's key
    assert stat.S_IMODE(key_path().stat().st_mode) == 0o600 and key_path().stat().st_size == 32
    assert RevState.from_bytes(foreign).payload == rev100.reference.payload  # there, it is theirs
    monkeypatch.undo()
    assert foreign != data
    with pytest.raises(UntrustedStateError, match=r"signed with another key .*--trust-states"):
        RevState.from_bytes(foreign)
    trusted = RevState.from_bytes(foreign, trust=True)
    rev100.restore(trusted)
    assert rev100.engine_names() == engine_names(engines_for(rev100.spec))


def test_damage_is_told_apart_from_a_foreign_signature(rev100):
    data = bytearray(rev100.reference.to_bytes())
    data[-40] ^= 0x01  # inside the sha256
    with pytest.raises(StateError, match="checksum"):
        RevState.from_bytes(bytes(data), trust=True)
    data = bytearray(rev100.reference.to_bytes())
    data[-1] ^= 0x01  # inside the signature
    with pytest.raises(UntrustedStateError, match="another key"):
        RevState.from_bytes(bytes(data))


def test_a_payload_yade_cannot_read_is_a_state_error(rev100):
    ref = rev100.reference
    half = RevState(F=ref.F, P=ref.P, cauchy=ref.cauchy, spec_key=ref.spec_key, payload=ref.payload[:5000])
    with pytest.raises(StateError, match="YADE cannot read the scene"):
        rev100.restore(half)
    rev100.restore(ref)
    assert len(omega().bodies) == rev100.spec.n_discs


def test_checkpoint_blobs_reaching_a_worker_are_checked(rev100, cache_dir):
    """The coupling's resume path (Setup with state bytes from run.h5) goes through RevState.from_bytes."""
    from coupling.protocol import Setup
    from coupling.store import GaussPointStore

    def setup(blob):
        message = Setup((0,), rev100.spec.to_dict(), cache_dir=str(cache_dir), keys={0: "k"}, states={"k": blob})
        GaussPointStore().setup(message)

    setup(rev100.reference.to_bytes())
    with pytest.raises(UntrustedStateError, match="--trust-states"):
        setup(_unsigned(rev100.reference.to_bytes()))
