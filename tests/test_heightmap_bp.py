"""Tests of crowdheads.heightmap.bp (min-sum loopy BP, O(L) messages)."""


import numpy as np
import pytest

from crowdheads.heightmap._jit import slp_vectorized
from crowdheads.heightmap.bp import (_half_step, bp_solve, energy, message, message_reference,
                                     pairwise_matrix)


class TestMessage:
    def test_linear_time_equals_brute_force(self):
        """Random beliefs, fractional / integer / large offsets, truncation and the unknown."""
        rng = np.random.default_rng(1)
        worst = 0.0
        for _ in range(1500):
            L = int(rng.integers(1, 30))
            h = (rng.random(L + 1) * rng.choice([0.1, 1.0, 5.0])).astype(np.float32)
            if rng.random() < 0.3:
                h[rng.integers(0, L + 1, 3)] = 100.0           # invalid labels
            m = float(rng.normal(0, 3) if rng.random() < 0.8 else rng.normal(0, 40))
            if rng.random() < 0.2:
                m = float(np.round(m))                         # integer offsets
            g = float(abs(rng.normal(0, 0.3))) if rng.random() < 0.7 else 0.0
            lam, K, Kvu = float(rng.random() * 0.5), float(rng.random() * 10), float(rng.random() * 10)
            a = message(h, m, g, lam, K, Kvu)
            b = message_reference(h, np.float32(m), np.float32(g), np.float32(lam), np.float32(K),
                                  np.float32(Kvu))
            worst = max(worst, float(np.abs(a - b).max()))
        assert worst < 1e-4

    def test_normalised_and_unknown_rules(self):
        h = np.array([0.5, 0.2, 0.9, 3.0], np.float32)      # L = 3 heights + unknown (3.0)
        out = message(h, 0.0, 0.0, 0.1, 2.0, 1.5)
        assert out.min() == pytest.approx(0.0)
        # unknown: min(min_a h(a) + lam K_vu, h(u)) = min(0.2 + 0.15, 3.0) = 0.35, minus min(out) = 0.2
        assert out[3] == pytest.approx(0.35 - 0.2)

    def test_pairwise_matrix_eq7(self):
        V = pairwise_matrix(3, 0.5, 0.1, 2.0, 1.5)
        assert V[0, 0] == pytest.approx(0.6) and V[2, 0] == pytest.approx(1.6)
        assert V[0, 2] == 2.0 and V[3, 1] == 1.5 and V[1, 3] == 1.5 and V[3, 3] == 0.0


def _grid_message(h, m, g, lam, K, Kvu):
    """The brute-force message normalised as the grid kernel stores it: unknown entry 0."""
    r = message_reference(h, m, g, lam, K, Kvu)
    return r - r[-1]


def _ref_half_step(D, msg, mr, gr, md, gd, kr, kd, c, lam, Kvu, Kdu, labels):
    H, W, _ = D.shape
    new = msg.copy()
    for y in range(H):
        for x in range(W):
            if (x + y) % 2 != c:
                continue
            bel = D[y, x].astype(np.float64)
            bel[-1] = Kdu
            bel = bel + msg[:, y, x].sum(0)
            labels[y, x] = int(np.argmin(bel))
            if x + 1 < W:
                new[0, y, x + 1] = _grid_message(bel - msg[1, y, x], mr[y, x], gr[y, x], lam, kr[y, x], Kvu)
            if x > 0:
                new[1, y, x - 1] = _grid_message(bel - msg[0, y, x], -mr[y, x - 1], gr[y, x - 1], lam, kr[y, x - 1], Kvu)
            if y + 1 < H:
                new[2, y + 1, x] = _grid_message(bel - msg[3, y, x], md[y, x], gd[y, x], lam, kd[y, x], Kvu)
            if y > 0:
                new[3, y - 1, x] = _grid_message(bel - msg[2, y, x], -md[y - 1, x], gd[y - 1, x], lam, kd[y - 1, x], Kvu)
    return new


def test_grid_half_step_equals_reference():
    """The grid kernel against the brute-force messages, with one truncation ``K_pq`` per
    edge (the contrast-sensitive term) and with the same ``K`` everywhere."""
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(10):
        H, W, L = int(rng.integers(2, 7)), int(rng.integers(2, 8)), int(rng.integers(1, 12))
        D = rng.random((H, W, L + 1)).astype(np.float32)
        mr = rng.normal(0, 3, (H, W)).astype(np.float32)
        md = rng.normal(0, 3, (H, W)).astype(np.float32)
        sel = rng.random((H, W)) < 0.2
        mr[sel] = np.round(mr[sel])
        gr = np.abs(rng.normal(0, 0.3, (H, W))).astype(np.float32)
        gd = np.abs(rng.normal(0, 0.3, (H, W))).astype(np.float32)
        msg = (rng.random((4, H, W, L + 1)) * 0.5).astype(np.float32)
        lam, K, Kvu, Kdu = (np.float32(v) for v in (rng.random() * 0.5, rng.random() * 8 + 0.1,
                                                    rng.random() * 8, rng.random()))
        if _ % 2:
            kr = (rng.random((H, W)) * 8 + 0.1).astype(np.float32)
            kd = (rng.random((H, W)) * 8 + 0.1).astype(np.float32)
        else:
            kr = kd = np.full((H, W), K, np.float32)
        lab = np.full((H, W), -1, np.int32)
        lab_ref = lab.copy()
        for c in (0, 1):
            exp = _ref_half_step(D, msg, mr, gr, md, gd, kr, kd, c, lam, Kvu, Kdu, lab_ref)
            with slp_vectorized():
                _half_step(D, msg, mr, gr, md, gd, kr, kd, c, lam, Kvu, Kdu, lab,
                           np.ones((H, W), np.uint8), True, np.float32(0.0))
            worst = max(worst, float(np.abs(exp - msg).max()))
        np.testing.assert_array_equal(lab, lab_ref)
    assert worst < 1e-4


def _brute_energy(D, lab, edges, lam, K, Kvu, Kdu):
    mr, gr, md, gd = edges[:4]
    H, W, L1 = D.shape
    kr, kd = edges[4:] if len(edges) == 6 else (np.full((H, W), K), np.full((H, W), K))
    L = L1 - 1
    e = 0.0
    for y in range(H):
        for x in range(W):
            a = lab[y, x]
            e += Kdu if a == L else D[y, x, a]
            if x + 1 < W:
                e += lam * pairwise_matrix(L, mr[y, x], gr[y, x], kr[y, x], Kvu)[a, lab[y, x + 1]]
            if y + 1 < H:
                e += lam * pairwise_matrix(L, md[y, x], gd[y, x], kd[y, x], Kvu)[a, lab[y + 1, x]]
    return e


@pytest.mark.parametrize("shape", [(1, 3), (3, 1)])
@pytest.mark.parametrize("per_edge", [False, True])
def test_chain_of_three_is_exact(shape, per_edge):
    """BP on a tree is exact: the MAP of a 3-pixel chain equals brute-force enumeration
    (with the scalar ``K`` and with one truncation per edge)."""
    rng = np.random.default_rng(7)
    L = 6
    for trial in range(20):
        D = rng.random(shape + (L + 1,)).astype(np.float32)
        edges = tuple(a.astype(np.float32) for a in (rng.normal(0, 1.5, shape), rng.random(shape) * 0.2,
                                                      rng.normal(0, 1.5, shape), rng.random(shape) * 0.2))
        if per_edge:
            edges += tuple((rng.random(shape) * 3 + 0.2).astype(np.float32) for _ in range(2))
        lam, K, Kvu, Kdu = 0.3, 3.0, 2.0, float(rng.random())
        lab, E, conv, _ = bp_solve(D, edges, lam, K, Kvu, Kdu, iterations=6)
        # every labelling of the chain p0 - p1 - p2 at once: E[a, b, c] = the unary terms plus
        # lam times the pairwise matrices of the edges p0-p1 and p1-p2 (_brute_energy's terms)
        pix = [np.unravel_index(k, shape) for k in range(3)]
        m, g = (edges[0], edges[1]) if shape == (1, 3) else (edges[2], edges[3])
        k_e = edges[4 if shape == (1, 3) else 5] if per_edge else np.full(shape, K)
        u = [np.append(D[p][:L], Kdu) for p in pix]
        P = [lam * pairwise_matrix(L, m[p], g[p], k_e[p], Kvu) for p in pix[:2]]
        Eall = (u[0][:, None, None] + u[1][None, :, None] + u[2][None, None, :]
                + P[0][:, :, None] + P[1][None, :, :])
        best = np.array(np.unravel_index(np.argmin(Eall), Eall.shape)).reshape(shape)
        best_e = _brute_energy(D, best, edges, lam, K, Kvu, Kdu)
        assert best_e == pytest.approx(Eall.min(), abs=1e-9)
        assert energy(D, lab, edges, lam, K, Kvu, Kdu) == pytest.approx(best_e, abs=1e-5)
        np.testing.assert_array_equal(lab, best)


def test_energy_matches_brute_force():
    rng = np.random.default_rng(3)
    D = rng.random((4, 5, 8)).astype(np.float32)
    edges = tuple(a.astype(np.float32) for a in (rng.normal(0, 1, (4, 5)), rng.random((4, 5)) * 0.2,
                                                  rng.normal(0, 1, (4, 5)), rng.random((4, 5)) * 0.2))
    lab = rng.integers(0, 8, (4, 5))
    assert energy(D, lab, edges, 0.2, 3.0, 1.5, 0.4) == pytest.approx(
        _brute_energy(D, lab, edges, 0.2, 3.0, 1.5, 0.4), rel=1e-5)
    # one truncation per edge: K is then unused
    ks = tuple((rng.random((4, 5)) * 2 + 0.1).astype(np.float32) for _ in range(2))
    e6 = energy(D, lab, edges + ks, 0.2, 99.0, 1.5, 0.4)
    assert e6 == pytest.approx(_brute_energy(D, lab, edges + ks, 0.2, None, 1.5, 0.4), rel=1e-5)
    assert e6 < energy(D, lab, edges, 0.2, 3.0, 1.5, 0.4)   # every K_pq < 3 and some jumps truncate


def test_energy_delta_equals_difference_of_energies():
    """The per-iteration energy update visits only changed pixels; it equals E(a) - E(b)
    for scattered changes, adjacent changes (edges with both ends changed) and the unknown."""
    from crowdheads.heightmap.bp import _energy_delta_kernel

    rng = np.random.default_rng(9)
    H, W, L = 9, 11, 6
    D = rng.random((H, W, L + 1)).astype(np.float32)
    edges = tuple(a.astype(np.float32) for a in (rng.normal(0, 1, (H, W)), rng.random((H, W)) * 0.2,
                                                  rng.normal(0, 1, (H, W)), rng.random((H, W)) * 0.2))
    ks = tuple((rng.random((H, W)) * 3 + 0.1).astype(np.float32) for _ in range(2))
    edges = edges + ks
    args = tuple(np.float32(v) for v in (0.4, 1.5, 0.6))   # lam, K_vu, K_du
    for frac in (0.05, 0.5, 1.0):
        b = rng.integers(0, L + 1, (H, W)).astype(np.int32)
        a = b.copy()
        ch = rng.random((H, W)) < frac
        a[ch] = rng.integers(0, L + 1, int(ch.sum()))
        de, n = _energy_delta_kernel(D, a, b, *edges, *args)
        assert n == int((a != b).sum())
        full = [energy(D, t, edges, 0.4, None, 1.5, 0.6) for t in (a, b)]
        assert de == pytest.approx(full[0] - full[1], abs=1e-9)


class TestBpSolve:
    def test_reported_energies_are_those_of_the_labels(self):
        """bp_solve updates the energy by the label changes; each one equals Eq. (2) of the
        labelling it belongs to."""
        rng = np.random.default_rng(4)
        H, W, L = 16, 18, 7
        D = rng.random((H, W, L + 1)).astype(np.float32)
        edges = tuple(a.astype(np.float32) for a in (rng.normal(0, 1, (H, W)), rng.random((H, W)) * 0.2,
                                                      rng.normal(0.5, 1, (H, W)), rng.random((H, W)) * 0.2))
        seen = []
        bp_solve(D, edges, 0.3, 3.0, 1.0, 0.5, iterations=12, change_tol=-1, energy_tol=-1,
                 callback=lambda it, lab, e: seen.append((lab.copy(), e)))
        assert len(seen) == 12 and len({round(e, 6) for _, e in seen}) > 1
        for lab, e in seen:
            assert e == pytest.approx(energy(D, lab, edges, 0.3, 3.0, 1.0, 0.5), rel=1e-9)

    def test_smooths_a_noisy_ramp_and_stops(self):
        """A vertical ramp (the prior's favourite) with noisy data: BP recovers it."""
        rng = np.random.default_rng(5)
        H, W, L = 30, 20, 12
        truth = (np.arange(H)[:, None] * -0.5 + 11).round().clip(0, L - 1).astype(int) * np.ones((1, W), int)
        D = rng.random((H, W, L + 1)).astype(np.float32) * 0.6
        D[np.arange(H)[:, None], np.arange(W)[None, :], truth] -= 0.3
        edges = (np.zeros((H, W), np.float32), np.zeros((H, W), np.float32),
                 np.full((H, W), 0.5, np.float32), np.zeros((H, W), np.float32))
        lab, E, conv, msg = bp_solve(np.clip(D, 0, None), edges, 0.3, 4.0, 4.0, 0.9, iterations=40)
        wta = D[..., :L].argmin(2)
        assert np.mean(lab == truth) > 0.95 > np.mean(wta == truth)
        assert E.ndim == 1 and E.dtype == np.float64 and len(E) <= 40
        assert conv and len(E) < 40
        assert E.min() == pytest.approx(energy(np.clip(D, 0, None), lab, edges, 0.3, 4.0, 4.0, 0.9))
        assert msg.shape == (4, H, W, L + 1) and msg.dtype == np.float32

    @pytest.mark.parametrize("K, Kvu", [(4.0, 1.5), (1.0, 3.0)])
    def test_messages_are_bounded_by_the_unknown_normalisation(self, K, Kvu):
        """Stored messages have ``M(u) = 0`` and ``-lam K_vu <= M(b) <= lam max(K, K_vu)``
        after many iterations (module docstring, "Normalisation"): no drift."""
        rng = np.random.default_rng(11)
        H, W, L = 12, 14, 9
        D = (rng.random((H, W, L + 1)) * 3).astype(np.float32)
        edges = (rng.normal(0, 2, (H, W)).astype(np.float32), np.abs(rng.normal(0, 0.3, (H, W))).astype(np.float32),
                 rng.normal(0, 2, (H, W)).astype(np.float32), np.abs(rng.normal(0, 0.3, (H, W))).astype(np.float32))
        lam = 0.7
        _, _, _, msg = bp_solve(D, edges, lam, K, Kvu, 0.4, iterations=25, change_tol=-1, energy_tol=-1,
                                active_set=False)
        # every message but those sent across the border (never written: zeros) is normalised
        assert np.all(msg[..., L] == 0.0)
        assert msg.min() >= -lam * Kvu - 1e-5
        assert msg.max() <= lam * max(K, Kvu) + 1e-5
        assert msg.min() < -1e-3 or msg.max() > 1e-3      # not trivially zero

    def test_unknown_wins_where_every_height_is_expensive(self):
        D = np.full((6, 6, 5), 2.0, np.float32)
        z = np.zeros((6, 6), np.float32)
        lab, E, _, _ = bp_solve(D, (z, z, z, z), 0.1, 3.0, 3.0, 0.5, iterations=5)
        assert np.all(lab == 4)

    def test_active_set_is_exact(self):
        """Skipping pixels whose incoming messages did not change gives the same messages,
        labels and energies as updating every pixel, and does skip work on a flat region."""
        rng = np.random.default_rng(11)
        H, W, L = 40, 36, 9
        D = (rng.random((H, W, L + 1)) * 0.8).astype(np.float32)
        D[:, :18, :L] = 1.5     # left half: every height expensive -> settles to unknown
        edges = (rng.normal(0, 0.5, (H, W)).astype(np.float32),
                 np.abs(rng.normal(0, 0.2, (H, W))).astype(np.float32),
                 rng.normal(0.8, 0.5, (H, W)).astype(np.float32),
                 np.abs(rng.normal(0, 0.2, (H, W))).astype(np.float32))
        runs = {}
        for a in (False, True):
            seen = []
            lab, E, conv, msg = bp_solve(D, edges, 0.4, 3.0, 1.0, 0.6, iterations=25, change_tol=-1,
                                         energy_tol=-1, active_set=a, active_tol=0.0,
                                         callback=lambda it, l, e: seen.append(l.copy()))
            runs[a] = (lab, E, msg, seen)
        np.testing.assert_array_equal(runs[True][0], runs[False][0])
        np.testing.assert_array_equal(runs[True][1], runs[False][1])
        np.testing.assert_array_equal(runs[True][2], runs[False][2])
        for s0, s1 in zip(runs[False][3], runs[True][3]):
            np.testing.assert_array_equal(s0, s1)

    def test_active_set_tolerance_is_close(self):
        """The default tolerance (round-off jitter skipped) ends where the full update does."""
        rng = np.random.default_rng(12)
        H, W, L = 40, 36, 9
        D = (rng.random((H, W, L + 1)) * 0.8).astype(np.float32)
        edges = (rng.normal(0, 0.5, (H, W)).astype(np.float32),
                 np.abs(rng.normal(0, 0.2, (H, W))).astype(np.float32),
                 rng.normal(0.8, 0.5, (H, W)).astype(np.float32),
                 np.abs(rng.normal(0, 0.2, (H, W))).astype(np.float32))
        full = bp_solve(D, edges, 0.4, 3.0, 1.0, 0.6, iterations=30, change_tol=-1, energy_tol=-1,
                        active_set=False)
        tol = bp_solve(D, edges, 0.4, 3.0, 1.0, 0.6, iterations=30, change_tol=-1, energy_tol=-1)
        assert np.mean(tol[0] == full[0]) >= 0.995
        assert tol[1].min() == pytest.approx(full[1].min(), rel=1e-4)
        # a large tolerance stops propagating information: visibly different
        coarse = bp_solve(D, edges, 0.4, 3.0, 1.0, 0.6, iterations=30, change_tol=-1, energy_tol=-1,
                          active_tol=10.0)
        assert np.mean(coarse[0] == full[0]) < 0.99

    def test_active_set_skips_settled_pixels(self):
        from crowdheads.heightmap.bp import _half_step
        H, W, L = 12, 12, 5
        D = np.full((H, W, L + 1), 2.0, np.float32)
        z = np.zeros((H, W), np.float32)
        msg = np.zeros((4, H, W, L + 1), np.float32)
        dirty = np.ones((H, W), np.uint8)
        lab = np.zeros((H, W), np.int32)
        for _ in range(30):   # a uniform problem reaches its fixed point exactly
            for c in (0, 1):
                with slp_vectorized():
                    _half_step(D, msg, z, z, z, z, z + 3, z + 3, c, np.float32(0.3),
                               np.float32(1.0), np.float32(0.5), lab, dirty, True, np.float32(0.0))
        assert dirty.sum() == 0 and np.all(lab == L)

    def test_rejects_bad_edges(self):
        with pytest.raises(ValueError, match="edge arrays"):
            bp_solve(np.zeros((3, 3, 4), np.float32), (np.zeros((2, 2)),) * 4, 0.1, 1, 1, 1)
