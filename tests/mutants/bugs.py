"""Planted bugs: each a one-place edit that a correct suite must catch.

A bug is ``(name, file, find, replace, what, first)``: ``find`` must occur exactly once in
``file``; ``first`` lists the tests most likely to catch it, which the runner tries before the
whole suite (only to save time: a bug they miss is still run against everything). See
``python -m tests.mutants --help`` and docs/testing.md.
"""

from __future__ import annotations

from typing import NamedTuple


class Bug(NamedTuple):
    name: str
    file: str
    find: str
    replace: str
    what: str
    first: tuple[str, ...] = ()


BUGS: tuple[Bug, ...] = (
    # -- model set-up: disorder, drive, noise, lattice, streams -----------------------------
    Bug(
        "no-epsilon-shift",
        "membrane_nb/model.py",
        "        u0 += shift\n",
        "",
        "initial positions without the epsilon shift (a survivor before issue 12)",
        ("tests/test_disorder.py",),
    ),
    Bug(
        "kappa-squared",
        "membrane_nb/model.py",
        "kappa[i] = kmin + (kmax - kmin) * u",
        "kappa[i] = kmin + (kmax - kmin) * u**2",
        "stiffness drawn as kappa_min + (kappa_max - kappa_min) u^2, not uniform",
        ("tests/test_disorder.py",),
    ),
    Bug(
        "epsilon-one-sided",
        "membrane_nb/model.py",
        "shift[i] = np.moveaxis(model.epsilon * (2.0 * u - 1.0), 2, 0)",
        "shift[i] = np.moveaxis(model.epsilon * u, 2, 0)",
        "equilibrium shifts on [0, epsilon] instead of [-epsilon, epsilon]",
        ("tests/test_disorder.py",),
    ),
    Bug(
        "delta-one-sided",
        "membrane_nb/model.py",
        "u0[i] += np.moveaxis(model.delta * (2.0 * u - 1.0), 2, 0)",
        "u0[i] += np.moveaxis(model.delta * u, 2, 0)",
        "initial kick on [0, delta] instead of [-delta, delta]",
        ("tests/test_disorder.py",),
    ),
    Bug(
        "rest-length-unshifted",
        "membrane_nb/model.py",
        "d = lat.bond_stencil.T[None] + flat[:, :, j] - flat[:, :, i]",
        "d = lat.bond_stencil.T[None] + flat[:, :, j] - flat[:, :, j]",
        "rest lengths from the unshifted lattice (every one a0) while the cells are shifted",
        ("tests/test_disorder.py",),
    ),
    Bug(
        "pm-drive-one-row-off",
        "membrane_nb/model.py",
        "return -model.F0 * np.exp(-n / model.xi)",
        "return -model.F0 * np.exp(-(n + 1) / model.xi)",
        "participatory drive shifted by one row",
        ("tests/test_dynamics.py::test_centre_of_mass_moves_at_total_force_over_c0_cells",),
    ),
    Bug(
        "pm-noise-weight-squared",
        "membrane_nb/model.py",
        "    return np.exp(-n / model.xi)\n",
        "    return np.exp(-2 * n / model.xi)\n",
        "participatory noise weight A_n = exp(-2 n / xi) instead of exp(-n / xi)",
        ("tests/test_dynamics.py::test_noise_variance_of_one_step_from_rest",),
    ),
    Bug(
        "noise-amplitude-halved",
        "membrane_nb/model.py",
        "amp = np.sqrt(2.0 * model.sigma * noise_weight(model) * dt) / model.c0",
        "amp = 0.5 * np.sqrt(2.0 * model.sigma * noise_weight(model) * dt) / model.c0",
        "noise amplitude halved",
        ("tests/test_dynamics.py::test_noise_variance_of_one_step_from_rest",),
    ),
    Bug(
        "fixed-edge-ignored",
        "membrane_nb/state.py",
        'n_mobile=m.N - 1 if m.far_edge == "fixed" else m.N,',
        "n_mobile=m.N,",
        "far_edge: fixed lets the last row move",
        ("tests/test_dynamics.py::test_clamped_far_edge_matches_the_numpy_reference_with_the_row_held",),
    ),
    Bug(
        "lattice-table-wrap",
        "membrane_nb/lattice.py",
        "j = (n + 1) * N + (m + off + fam) % N",
        "j = (n + 1) * N + (m + off + fam) % (N - 1)",
        "bond table: a wrap-around bond to the wrong column",
        ("tests/test_lattice.py",),
    ),
    Bug(
        "streams-share-a-key",
        "membrane_nb/rng.py",
        "k = _mix64(k ^ ((int(stream) * _GAMMA) & _MASK))",
        "k = _mix64(k ^ ((1 * _GAMMA) & _MASK))",
        "every stream (kappa, shift, kick, noise) gets the same key: correlated draws",
        ("tests/test_known_answers.py", "tests/test_rng.py"),
    ),
    Bug(
        "realization-key-offset",
        "membrane_nb/rng.py",
        "return _mix64(k + ((realization + 1) * _GAMMA))",
        "return _mix64(k + ((realization + 2) * _GAMMA))",
        "stream keys shifted by one realization (every result changes silently)",
        ("tests/test_known_answers.py",),
    ),
    # -- kernels ------------------------------------------------------------------------------
    Bug(
        "heun-corrector-is-euler",
        "membrane_nb/kernels/step.py",
        "x = ur[0, n, m] + half * (f[0, n, m] + f[2, n, m]) + w[0, n, m]",
        "x = ur[0, n, m] + dt_c0 * f[0, n, m] + w[0, n, m]",
        "Heun's corrector reduced to an Euler step (x component)",
        ("tests/test_dynamics.py::test_kernel_matches_numpy_reference_with_noise",),
    ),
    Bug(
        "spring-sign",
        "membrane_nb/kernels/bonds.py",
        "g = k * (length - l0) / length",
        "g = k * (l0 - length) / length",
        "spring force with the wrong sign",
        ("tests/test_forces.py",),
    ),
    Bug(
        "spring-floor-dropped",
        "membrane_nb/kernels/bonds.py",
        "length = np.sqrt(max(dx * dx + dy * dy, tiny))",
        "length = np.sqrt(dx * dx + dy * dy)",
        "no floor on the bond length: coincident cells give 0/0",
        ("tests/test_forces.py",),
    ),
    Bug(
        "even-row-wrap-column",
        "membrane_nb/kernels/bonds.py",
        "            h + u[0, j, N - 1] - u[0, n, 0],\n            u[1, j, N - 1] - u[1, n, 0] - h,\n",
        "            h + u[0, j, N - 2] - u[0, n, 0],\n            u[1, j, N - 2] - u[1, n, 0] - h,\n",
        "kernel: the wrap-around bond of even rows to the wrong column",
        ("tests/test_forces.py",),
    ),
    Bug(
        "drive-on-y",
        "membrane_nb/kernels/bonds.py",
        "fy = zero + pairs[k, 1, m] + pairs[k, 3, m]",
        "fy = drive_n + pairs[k, 1, m] + pairs[k, 3, m]",
        "the active force also pulls along y",
        ("tests/test_dynamics.py::test_kernel_matches_numpy_reference_with_noise",),
    ),
    Bug(
        "box-muller-same-angle",
        "membrane_nb/kernels/counter_rng.py",
        "    return r * c, r * s\n",
        "    return r * c, r * c\n",
        "both Box-Muller normals from the cosine",
        ("tests/test_known_answers.py", "tests/test_rng.py"),
    ),
    Bug(
        "hash-constant",
        "membrane_nb/kernels/counter_rng.py",
        "_M2 = np.uint64(0x94D049BB133111EB)",
        "_M2 = np.uint64(0x94D049BB133111EA)",
        "one bit of a SplitMix64 constant changed",
        ("tests/test_known_answers.py",),
    ),
    Bug(
        "noise-counter-layout",
        "membrane_nb/kernels/step.py",
        "base = np.uint64(step) * np.uint64(N * N) + np.uint64(n * N)",
        "base = np.uint64(step) * np.uint64(N * N) + np.uint64(n)",
        "noise counters of neighbouring rows overlap (rows share normals)",
        ("tests/test_dynamics.py::test_kernel_matches_numpy_reference_with_noise",),
    ),
    Bug(
        "divergence-unchecked",
        "membrane_nb/kernels/bonds.py",
        "    return (not (abs(x) < limit)) | (not (abs(y) < limit))\n",
        "    return False\n",
        "Euler never reports a non-finite or runaway cell",
        ("tests/test_failures.py",),
    ),
    # -- observables ----------------------------------------------------------------------------
    Bug(
        "piv-tau-1.01",
        "membrane_nb/observer.py",
        "return (self.state.u.astype(np.float64) - self._piv_start) / self._tau",
        "return (self.state.u.astype(np.float64) - self._piv_start) / (1.01 * self._tau)",
        "PIV velocities divided by 1.01 tau (a survivor before issue 12)",
        ("tests/test_observables.py",),
    ),
    Bug(
        "phi-with-abs-vx",
        "membrane_nb/observables.py",
        "den = np.hypot(vx, vy).mean(axis=2)",
        "den = np.abs(vx).mean(axis=2)",
        "phi_n with <|V_X|> for <|V|>",
        ("tests/test_observables.py",),
    ),
    Bug(
        "zero-below-inverted",
        "membrane_nb/observables.py",
        "keep = -vx >= zero_below",
        "keep = vx >= zero_below",
        "order_parameter.zero_below keeps the cells it should zero",
        ("tests/test_observables.py::test_order_parameter_zero_below_by_hand",),
    ),
    Bug(
        "row-velocity-drops-a-column",
        "membrane_nb/observables.py",
        "return v[:, 0].mean(axis=2, dtype=np.float64)",
        "return v[:, 0, :, 1:].mean(axis=2, dtype=np.float64)",
        "row velocity averaged without column 0",
        ("tests/test_observables.py",),
    ),
    Bug(
        "traction-sign",
        "membrane_nb/observables.py",
        "t = -f_spring[:, :, list(layers), :].astype(np.float64)",
        "t = f_spring[:, :, list(layers), :].astype(np.float64)",
        "traction with the sign of the spring force",
        ("tests/test_observables.py", "tests/test_dynamics.py"),
    ),
    Bug(
        "cvv-diagonals-swapped",
        "membrane_nb/observables.py",
        "for d, family in ((1, 1), (2, 0)):",
        "for d, family in ((1, 0), (2, 1)):",
        "velocity correlation: the two bond diagonals swapped",
        ("tests/test_observables.py",),
    ),
    Bug(
        "cvv-not-normalised",
        "membrane_nb/observables.py",
        "cvv = out / v2 if v2 > 0 else np.zeros_like(out)",
        "cvv = out",
        "velocity correlation not divided by <v^2>",
        ("tests/test_observables.py",),
    ),
    Bug(
        "velocity-units",
        "membrane_nb/observables.py",
        '_V("row_velocity", (_R, time_dim("row_velocity"), "row"), "a0/t0",',
        '_V("row_velocity", (_R, time_dim("row_velocity"), "row"), "a0",',
        "row velocity labelled in a0 instead of a0/t0",
        ("tests/test_cf.py", "tests/test_golden.py"),
    ),
    # -- sweeps ---------------------------------------------------------------------------------
    Bug(
        "sweep-values-reversed",
        "membrane_nb/sweep/grid.py",
        "value = cfg.grid[keys.index(key)][1][i]",
        "value = cfg.grid[keys.index(key)][1][-1 - i]",
        "grid points run with the values of the mirrored point (coordinates mislabelled)",
        ("tests/test_sweep.py",),
    ),
    Bug(
        "sweep-seed-per-point",
        "membrane_nb/sweep/grid.py",
        "        out.append(Point(index=idx, coords=coords, raw=raw))",
        '        raw.setdefault("run", {})["seed"] = 1000 + len(out)\n'
        "        out.append(Point(index=idx, coords=coords, raw=raw))",
        "each grid point gets its own seed: no common random numbers",
        ("tests/test_sweep.py", "tests/test_golden.py"),
    ),
    Bug(
        "sweep-any-file-is-done",
        "membrane_nb/sweep/driver.py",
        '            return ds.attrs.get("point_key") == key',
        "            return True",
        "resume takes any readable point file as finished, whoever wrote it",
        ("tests/test_sweep.py::test_rerun_skips_finished_points_and_gives_the_same_dataset",),
    ),
    Bug(
        "combine-order",
        "membrane_nb/sweep/driver.py",
        "arr = np.stack([ds[name].values for ds in dsets]).reshape(shape + var.shape)",
        "arr = np.stack([ds[name].values for ds in dsets][::-1]).reshape(shape + var.shape)",
        "combine puts the point results in reverse grid order",
        ("tests/test_sweep.py",),
    ),
    # -- I/O and the command line -------------------------------------------------------------------
    Bug(
        "write-in-place",
        "membrane_nb/files.py",
        "    tmp = Path(name)\n",
        "    os.unlink(name)\n    tmp = path\n",
        "outputs written in place, not through a temporary file",
        ("tests/test_outputs.py",),
    ),
    Bug(
        "input-not-protected",
        "membrane_nb/files.py",
        "    _refuse_inputs(path, inputs, what)\n    if path.is_dir():",
        "    if path.is_dir():",
        "an output path naming the input scene is accepted (with --force it destroys the input)",
        ("tests/test_outputs.py", "tests/test_inputs.py"),
    ),
    Bug(
        "int32-unchecked",
        "membrane_nb/io.py",
        "if var.size == 0 or (i32.min <= var.values.min() and var.values.max() <= i32.max):",
        "if True:",
        "int64 values written as int32 even when they do not fit",
        ("tests/test_cf.py",),
    ),
    Bug(
        "seed-attribute",
        "membrane_nb/io.py",
        '"seed": scene.run.seed,',
        '"seed": 0,',
        "the dataset records the wrong seed",
        ("tests/test_golden.py",),
    ),
    Bug(
        "exit-status-input",
        "membrane_nb/cli.py",
        "EXIT_WRITE, EXIT_INPUT, EXIT_DIVERGED = 1, 2, 3",
        "EXIT_WRITE, EXIT_INPUT, EXIT_DIVERGED = 1, 1, 3",
        "bad input exits with the status of a write failure",
        ("tests/test_inputs.py",),
    ),
    Bug(
        "unknown-key-ignored",
        "membrane_nb/scene.py",
        "            raise _unknown(key, str(name), schema)\n",
        "            continue\n",
        "an unknown scene key is silently ignored",
        ("tests/test_scene.py", "tests/test_inputs.py", "tests/test_properties.py::test_unknown_keys_are_errors"),
    ),
)
