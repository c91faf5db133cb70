"""The device mesh helpers (`exojax.parallel`) and the multi-process options' checks, in one process."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from exojax import cli
from exojax.parallel import (ENVS, MEMBERS, join, make_mesh, member_shards, per_block, spec, spmd, take_member,
                             to_host)

TINY = str(Path(__file__).resolve().parents[1] / "experiments" / "tiny.toml")


@pytest.mark.parametrize("members, devices, groups", [(2, 2, 2), (4, 2, 2), (3, 2, 1), (1, 2, 1), (6, 4, 2),
                                                      (8, 8, 8)])
def test_member_groups_are_the_gcd(members, devices, groups):
    assert member_shards(members, devices) == groups


def test_mesh_shape_and_errors():
    mesh = make_mesh(2, 1)
    assert mesh.shape == {ENVS: 2, MEMBERS: 1} and list(mesh.devices.flat) == jax.devices()
    assert make_mesh(1, 2).shape == {ENVS: 1, MEMBERS: 2}
    with pytest.raises(ValueError, match="needs 4 devices, got 2"):
        make_mesh(2, 2)


def test_spmd_blocks_collectives_and_host_copy():
    """Each device sees its block without the leading axis; psum over ENVS adds the blocks; to_host gathers."""
    mesh = make_mesh(2, 1)

    def block(x):
        return {"x": x * 2.0, "total": jax.lax.psum(x.sum(), ENVS), "index": jax.lax.axis_index(ENVS)}

    x = np.arange(6, dtype=np.float32).reshape(2, 3)
    out = spmd(per_block(block), mesh, in_specs=spec(ENVS), out_specs=spec(ENVS))(x)
    host = to_host(out)
    np.testing.assert_array_equal(host["x"], 2 * x)
    np.testing.assert_array_equal(host["total"], [15.0, 15.0])
    np.testing.assert_array_equal(host["index"], [0, 1])
    assert out["x"].sharding.spec == spec(ENVS) and len(out["x"].sharding.device_set) == 2


def test_take_member_is_replicated_everywhere():
    mesh = make_mesh(1, 2)
    x = jax.device_put(jnp.arange(8.0).reshape(1, 2, 4), jax.sharding.NamedSharding(mesh, spec(ENVS, MEMBERS)))
    one = take_member({"a": x}, 1)["a"]
    np.testing.assert_array_equal(np.asarray(one), [[4.0, 5.0, 6.0, 7.0]])
    assert one.sharding.is_fully_replicated and len(one.sharding.device_set) == jax.device_count()


def test_join_checks_its_arguments_before_starting_anything():
    with pytest.raises(ValueError, match="--process-id 2 must be in 0..1"):
        join("127.0.0.1:1", 2, 2)
    with pytest.raises(ValueError, match="HOST:PORT"):
        join("localhost", 2, 0)


@pytest.mark.parametrize("args, message", [
    (["--coordinator", "127.0.0.1:1"], "go together"),
    (["--coordinator", "127.0.0.1:1", "--num-processes", "2", "--process-id", "0"], "needs --out DIR"),
    (["--coordinator", "127.0.0.1:1", "--num-processes", "2", "--process-id", "5", "--out", "x"], "0..1"),
])
@pytest.mark.parametrize("command", [["train", "--config", TINY], ["sweep", "--config", TINY, "--seeds", "0-1"]])
def test_multi_process_options_are_checked(command, args, message, capsys):
    assert cli.main([*command, *args]) == 2
    assert message in capsys.readouterr().err
