# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled per-sample loops of the analysis hot path.

Kinematics: ``leg_ik_principal`` (the principal branch of section 2.2, ``leg_ik._branches``
with no flips), ``dh_frames`` (Eq. 2.1-2.9, ``leg_fk.leg_frames_in_hip``), ``body_positions``
(the masses of Fig. 5.1), ``rnea_inputs`` (pinocchio's q, v, a by central differences).
Gait: ``pelvis_and_foot_poses``
(``gait.world.pelvis_and_foot_poses``), ``feet_stats`` and ``joint_load_stats`` (one pass each
for the checks of gait/checks.py). Support and dynamics: ``sole_corners``, ``support_margins``,
``quad_distance``, ``zmp_multimass`` (Eq. 4.3), ``contact_split`` and ``leg_torques`` (the
rule of kinematics/dynamics.py). The tests compare each with a numpy form (in the package
where the product uses it, else in tests/gait/references.py or tests/kinematics/references.py).

Arrays are C-contiguous float64; shapes are given per function. ``leg_torques`` and
``rnea_inputs`` return their outputs; the others write into the arrays they are given.
No Python objects are touched inside the loops. One module of ~710 lines: one extension to
build, and the loops share their inline helpers (hulls, distances, soles).
"""

from libc.math cimport sin, cos, atan2, asin, acos, sqrt, fabs, fmax, fmin, hypot, INFINITY, NAN, M_PI


cdef inline double _clip(double x, double lo, double hi) nogil:
    return lo if x < lo else (hi if x > hi else x)


cdef inline double _wrap(double a) nogil:
    while a > M_PI:
        a -= 2.0 * M_PI
    while a < -M_PI:
        a += 2.0 * M_PI
    return a


def leg_ik_principal(double l3, double l4, double l6, const double[:, :, ::1] poses,
                     double[:, ::1] q, double[::1] deficit):
    """Principal IK branch for (M, 4, 4) foot poses in the hip frame 0.

    Writes q (M, 6) [rad] (knee >= 0, |hip roll| <= pi/2, ankle roll = atan2(w_y, w_z)) and
    deficit (M,) [m], how far each ankle is outside the reachable annulus (<= 0: reachable).
    """
    cdef Py_ssize_t i, n = poses.shape[0]
    cdef double ax, ay, az, l05, c4, knee, wx, wy, wz, roll, c6, s6
    cdef double m01, m11, m21, m22, m20, hr, hy, ps, c1, s1, bx, bz, th3, th5
    cdef double r00, r01, r02, r10, r11, r12, r20, r21, r22
    with nogil:
        for i in range(n):
            r00 = poses[i, 0, 0]; r01 = poses[i, 0, 1]; r02 = poses[i, 0, 2]
            r10 = poses[i, 1, 0]; r11 = poses[i, 1, 1]; r12 = poses[i, 1, 2]
            r20 = poses[i, 2, 0]; r21 = poses[i, 2, 1]; r22 = poses[i, 2, 2]
            # Eq. 2.11: ankle origin; Eq. 2.12: its distance to the hip
            ax = poses[i, 0, 3] + l6 * r02
            ay = poses[i, 1, 3] + l6 * r12
            az = poses[i, 2, 3] + l6 * r22
            l05 = sqrt(ax * ax + ay * ay + az * az)
            deficit[i] = l05 - (l3 + l4)
            if fabs(l3 - l4) - l05 > deficit[i]:
                deficit[i] = fabs(l3 - l4) - l05
            c4 = (l05 * l05 - l3 * l3 - l4 * l4) / (2.0 * l3 * l4)  # Eq. 2.13
            knee = acos(_clip(c4, -1.0, 1.0))
            # Eq. 2.14-2.17: the hip seen from the ankle in foot axes, w = -R^T ankle
            wx = -(r00 * ax + r10 * ay + r20 * az)
            wy = -(r01 * ax + r11 * ay + r21 * az)
            wz = -(r02 * ax + r12 * ay + r22 * az)
            roll = atan2(wy, wz)
            c6 = cos(roll)
            s6 = sin(roll)
            # M = R Rx(-theta6) = Rz(theta1) Rx(theta2) Ry(theta_pitch)
            m01 = r01 * c6 - r02 * s6
            m11 = r11 * c6 - r12 * s6
            m21 = r21 * c6 - r22 * s6
            m22 = r21 * s6 + r22 * c6
            m20 = r20
            hr = asin(_clip(m21, -1.0, 1.0))  # Eq. 2.21
            hy = atan2(-m01, m11)  # Eq. 2.22
            ps = atan2(-m20, m22)  # Eq. 2.34
            c1 = cos(hy)
            s1 = sin(hy)
            bx = c1 * ax + s1 * ay
            bz = cos(hr) * az - sin(hr) * (c1 * ay - s1 * ax)
            th3 = atan2(-bx, -bz) - atan2(l4 * sin(knee), l3 + l4 * cos(knee))  # Eq. 2.30
            th5 = ps - th3 - knee  # Eq. 2.35
            q[i, 0] = _wrap(hy)
            q[i, 1] = _wrap(hr)
            q[i, 2] = _wrap(th3)
            q[i, 3] = knee
            q[i, 4] = _wrap(th5)
            q[i, 5] = roll


def dh_frames(const double[::1] theta_offset, const double[::1] alpha, const double[::1] a,
              const double[::1] d, const double[:, ::1] foot_rotation, const double[:, ::1] q,
              double[:, :, :, ::1] out):
    """D-H frames 0..6 and the foot frame in frame 0 (Eq. 2.1, 2.8, 2.9).

    q: (M, 6) [rad]; out: (M, 8, 4, 4).
    """
    cdef Py_ssize_t s, k, r, c, n = q.shape[0]
    cdef double ct, st, ca, sa, h[4][4], acc
    with nogil:
        for s in range(n):
            for r in range(4):
                for c in range(4):
                    out[s, 0, r, c] = 1.0 if r == c else 0.0
            for k in range(6):
                ct = cos(q[s, k] + theta_offset[k])
                st = sin(q[s, k] + theta_offset[k])
                ca = cos(alpha[k])
                sa = sin(alpha[k])
                h[0][0] = ct; h[0][1] = -ca * st; h[0][2] = sa * st; h[0][3] = a[k] * ct
                h[1][0] = st; h[1][1] = ca * ct; h[1][2] = -sa * ct; h[1][3] = a[k] * st
                h[2][0] = 0.0; h[2][1] = sa; h[2][2] = ca; h[2][3] = d[k]
                for r in range(3):
                    for c in range(4):
                        acc = (out[s, k, r, 0] * h[0][c] + out[s, k, r, 1] * h[1][c]
                               + out[s, k, r, 2] * h[2][c])
                        if c == 3:
                            acc = acc + out[s, k, r, 3]
                        out[s, k + 1, r, c] = acc
                out[s, k + 1, 3, 0] = 0.0; out[s, k + 1, 3, 1] = 0.0
                out[s, k + 1, 3, 2] = 0.0; out[s, k + 1, 3, 3] = 1.0
            for r in range(3):
                for c in range(3):
                    out[s, 7, r, c] = (out[s, 6, r, 0] * foot_rotation[0, c] + out[s, 6, r, 1] * foot_rotation[1, c]
                                       + out[s, 6, r, 2] * foot_rotation[2, c])
                out[s, 7, r, 3] = out[s, 6, r, 3]
            out[s, 7, 3, 0] = 0.0; out[s, 7, 3, 1] = 0.0; out[s, 7, 3, 2] = 0.0; out[s, 7, 3, 3] = 1.0


def body_positions(const double[:, :, ::1] pelvis, const double[::1] hip_y, const double[:, :, :, :, ::1] frames,
                   const long[::1] frame_index, const double[:, :, ::1] com_local, const double[:, ::1] upper_com,
                   double[:, :, ::1] out):
    """World positions of the concentrated masses.

    pelvis: (M, 4, 4); hip_y: (2,) hip origin y in the pelvis frame; frames: (2, M, 8, 4, 4);
    frame_index: (L,); com_local: (2, L, 4) homogeneous, per leg; upper_com: (U, 3) in the pelvis frame;
    out: (M, 2 L + U, 3) ordered right-leg bodies, left-leg bodies, upper body.
    """
    cdef Py_ssize_t s, leg, b, r, f, nl = com_local.shape[1], nu = upper_com.shape[0], n = pelvis.shape[0]
    cdef double p0[3]
    cdef double x, y, z
    with nogil:
        for s in range(n):
            for leg in range(2):
                for b in range(nl):
                    f = frame_index[b]
                    for r in range(3):
                        p0[r] = (frames[leg, s, f, r, 0] * com_local[leg, b, 0]
                                 + frames[leg, s, f, r, 1] * com_local[leg, b, 1]
                                 + frames[leg, s, f, r, 2] * com_local[leg, b, 2] + frames[leg, s, f, r, 3])
                    x = p0[0]
                    y = p0[1] + hip_y[leg]
                    z = p0[2]
                    for r in range(3):
                        out[s, leg * nl + b, r] = (pelvis[s, r, 0] * x + pelvis[s, r, 1] * y + pelvis[s, r, 2] * z
                                                   + pelvis[s, r, 3])
            for b in range(nu):
                for r in range(3):
                    out[s, 2 * nl + b, r] = (pelvis[s, r, 0] * upper_com[b, 0] + pelvis[s, r, 1] * upper_com[b, 1]
                                             + pelvis[s, r, 2] * upper_com[b, 2] + pelvis[s, r, 3])


cdef inline double _cross(double ox, double oy, double ax, double ay, double bx, double by) nogil:
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


cdef int _hull(double* px, double* py, int n, double* hx, double* hy) nogil:
    """Monotone chain on n <= 8 points (sorted in place); writes the CCW hull, returns its size."""
    cdef int i, j, k = 0, lower
    cdef double tx, ty
    for i in range(1, n):  # insertion sort by (x, y)
        tx = px[i]; ty = py[i]; j = i - 1
        while j >= 0 and (px[j] > tx or (px[j] == tx and py[j] > ty)):
            px[j + 1] = px[j]; py[j + 1] = py[j]; j -= 1
        px[j + 1] = tx; py[j + 1] = ty
    for i in range(n):
        while k >= 2 and _cross(hx[k - 2], hy[k - 2], hx[k - 1], hy[k - 1], px[i], py[i]) <= 1e-15:
            k -= 1
        hx[k] = px[i]; hy[k] = py[i]; k += 1
    lower = k + 1
    for i in range(n - 2, -1, -1):
        while k >= lower and _cross(hx[k - 2], hy[k - 2], hx[k - 1], hy[k - 1], px[i], py[i]) <= 1e-15:
            k -= 1
        hx[k] = px[i]; hy[k] = py[i]; k += 1
    return k - 1


cdef double _signed_distance(double* hx, double* hy, int nv, double qx, double qy) nogil:
    cdef int i, j
    cdef double ex, ey, length, line, t, dx, dy, seg, inside_d = INFINITY, outside_d = INFINITY
    cdef bint inside = True
    for i in range(nv):
        j = i + 1 if i + 1 < nv else 0
        ex = hx[j] - hx[i]; ey = hy[j] - hy[i]
        length = sqrt(ex * ex + ey * ey)
        if length < 1e-12:
            continue
        line = (ex * (qy - hy[i]) - ey * (qx - hx[i])) / length
        if line < 0:
            inside = False
        if line < inside_d:
            inside_d = line
        t = _clip(((qx - hx[i]) * ex + (qy - hy[i]) * ey) / (length * length), 0.0, 1.0)
        dx = qx - hx[i] - t * ex; dy = qy - hy[i] - t * ey
        seg = sqrt(dx * dx + dy * dy)
        if seg < outside_d:
            outside_d = seg
    return inside_d if inside else -outside_d


def support_margins(const double[:, :, :, ::1] corners, const unsigned char[:, ::1] contact,
                    const double[:, :, ::1] queries, double[:, ::1] margins, double[:, :, ::1] hull):
    """Signed distance of K query tracks to the convex hull of the soles in contact.

    corners: (2, N, 4, 2) world sole corners; contact: (2, N) 0/1; queries: (K, N, 2);
    margins: (K, N) out [m], inside positive, -inf where no foot is down or the query is NaN;
    hull: (N, 8, 2) out, CCW vertices padded with NaN.
    """
    cdef Py_ssize_t s, k, leg, c, nk = queries.shape[0], n = contact.shape[1]
    cdef double px[8], py[8], hx[9], hy[9]
    cdef int m, nv, v
    with nogil:
        for s in range(n):
            m = 0
            for leg in range(2):
                if contact[leg, s]:
                    for c in range(4):
                        px[m] = corners[leg, s, c, 0]; py[m] = corners[leg, s, c, 1]; m += 1
            for v in range(8):
                hull[s, v, 0] = NAN; hull[s, v, 1] = NAN
            if m == 0:
                for k in range(nk):
                    margins[k, s] = -INFINITY
                continue
            nv = _hull(px, py, m, hx, hy)
            for v in range(nv):
                hull[s, v, 0] = hx[v]; hull[s, v, 1] = hy[v]
            for k in range(nk):
                if queries[k, s, 0] != queries[k, s, 0] or queries[k, s, 1] != queries[k, s, 1]:
                    margins[k, s] = -INFINITY
                else:
                    margins[k, s] = _signed_distance(hx, hy, nv, queries[k, s, 0], queries[k, s, 1])


cdef double _point_segment(double px, double py, double ax, double ay, double bx, double by) nogil:
    cdef double ex = bx - ax, ey = by - ay, t, dx, dy
    t = _clip(((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey), 0.0, 1.0)
    dx = px - ax - t * ex; dy = py - ay - t * ey
    return sqrt(dx * dx + dy * dy)


cdef double _quad_dist(const double[:, :, ::1] a, const double[:, :, ::1] b, Py_ssize_t s) nogil:
    cdef Py_ssize_t i, j, k
    cdef double d, best, nx, ny, nl, amin, amax, bmin, bmax, pa, pb, depth = INFINITY, ov
    for j in range(8):
        k = (j % 4) + 1 if (j % 4) < 3 else 0
        if j < 4:
            nx = -(a[s, k, 1] - a[s, j, 1]); ny = a[s, k, 0] - a[s, j, 0]
        else:
            nx = -(b[s, k, 1] - b[s, j - 4, 1]); ny = b[s, k, 0] - b[s, j - 4, 0]
        nl = sqrt(nx * nx + ny * ny)
        if nl < 1e-12:
            continue
        nx = nx / nl; ny = ny / nl
        amin = INFINITY; amax = -INFINITY; bmin = INFINITY; bmax = -INFINITY
        for i in range(4):
            pa = nx * a[s, i, 0] + ny * a[s, i, 1]
            pb = nx * b[s, i, 0] + ny * b[s, i, 1]
            if pa < amin: amin = pa
            if pa > amax: amax = pa
            if pb < bmin: bmin = pb
            if pb > bmax: bmax = pb
        if amax < bmin or bmax < amin:
            depth = -1.0  # separated
            break
        ov = (amax if amax < bmax else bmax) - (amin if amin > bmin else bmin)
        if ov < depth:
            depth = ov
    if depth >= 0.0:
        return -depth
    best = INFINITY
    for i in range(4):
        for j in range(4):
            k = j + 1 if j < 3 else 0
            d = _point_segment(a[s, i, 0], a[s, i, 1], b[s, j, 0], b[s, j, 1], b[s, k, 0], b[s, k, 1])
            if d < best:
                best = d
            d = _point_segment(b[s, i, 0], b[s, i, 1], a[s, j, 0], a[s, j, 1], a[s, k, 0], a[s, k, 1])
            if d < best:
                best = d
    return best


def quad_distance(const double[:, :, ::1] a, const double[:, :, ::1] b, double[::1] out):
    """(N,) distance between convex quads a, b: (N, 4, 2) [m]. When they overlap it is minus
    the penetration depth: the shortest push along an edge normal that separates them
    (separating-axis theorem)."""
    cdef Py_ssize_t s
    with nogil:
        for s in range(a.shape[0]):
            out[s] = _quad_dist(a, b, s)


def feet_stats(const double[:, :, :, ::1] corners, const double[:, ::1] lift, double foot_height,
               const unsigned char[:, ::1] contact, const double[:, ::1] raw_lift, double dt,
               long[::1] where, double[::1] value):
    """Foot-foot distance, collision, swing clearance and touchdown speed in one pass.

    corners: (2, N, 4, 2) world soles; lift: (2, N) [m]; contact: (2, N); raw_lift: (2, N + 2)
    unclipped lift over samples -1..N. Soles only meet when their heights differ by less than
    the foot height. Outputs (index, value):
    0: closest soles (sample, distance; over all samples if they never share a height),
    1: first collision (sample or -1, distance), 2: lowest swing peak (leg, height; 0 if a leg
    never swings), 3: that peak's sample, 4: hardest touchdown (leg, speed), 5: its sample.
    """
    cdef Py_ssize_t s, leg, n = contact.shape[1]
    cdef double d, dmin_rel = INFINITY, dmin_all = INFINITY, peak, vz
    cdef long i_rel = -1, i_all = 0, i_peak
    cdef bint relevant
    with nogil:
        where[1] = -1; value[1] = 0.0
        for s in range(n):
            d = _quad_dist(corners[0], corners[1], s)
            relevant = fabs(lift[0, s] - lift[1, s]) < foot_height
            if d < dmin_all:
                dmin_all = d; i_all = s
            if relevant and d < dmin_rel:
                dmin_rel = d; i_rel = s
            if relevant and d < 0 and where[1] < 0:
                where[1] = s; value[1] = d
        if i_rel >= 0:
            where[0] = i_rel; value[0] = dmin_rel
        else:
            where[0] = i_all; value[0] = dmin_all
        value[2] = INFINITY; where[2] = 0; where[3] = 0
        for leg in range(2):
            peak = -INFINITY; i_peak = -1
            for s in range(n):
                if not contact[leg, s] and lift[leg, s] > peak:
                    peak = lift[leg, s]; i_peak = s
            if i_peak < 0:
                peak = 0.0; i_peak = 0
            if peak < value[2]:
                value[2] = peak; where[2] = leg; where[3] = i_peak
        value[4] = 0.0; where[4] = 0; where[5] = 0
        for leg in range(2):
            for s in range(n):
                # a touchdown: in contact now, not at the previous sample (cyclically)
                if contact[leg, s] and not contact[leg, s - 1 if s > 0 else n - 1]:
                    vz = fabs(raw_lift[leg, s + 1] - raw_lift[leg, s]) / dt
                    if vz > value[4]:
                        value[4] = vz; where[4] = leg; where[5] = s


def pelvis_and_foot_poses(const double[:, ::1] walk, const double[:, :, ::1] feet_in_walk, const double[:, ::1] feet_yaw,
                          double hip_height, double torso_pitch, const double[::1] hip_y,
                          double[:, :, ::1] pelvis, double[:, :, :, ::1] poses):
    """Pelvis in the world and each foot in its hip frame 0.

    walk: (M, 3) walking frame (x, y, yaw) in the world; feet_in_walk: (2, M, 3) foot
    positions in W (z = lift); feet_yaw: (2, M); pelvis: (M, 4, 4) out = W o T(0, 0, H) o Ry(pitch);
    poses: (2, M, 4, 4) out, R = Ry(-pitch) Rz(yaw_foot), p = Ry(-pitch) (foot - hip) in W.
    """
    cdef Py_ssize_t s, leg, m = walk.shape[0]
    cdef double cp = cos(torso_pitch), sp = sin(torso_pitch), cy, sy, cf, sf, rx, ry, rz
    with nogil:
        for s in range(m):
            cy = cos(walk[s, 2]); sy = sin(walk[s, 2])
            # Rz(yaw) Ry(pitch)
            pelvis[s, 0, 0] = cy * cp; pelvis[s, 0, 1] = -sy; pelvis[s, 0, 2] = cy * sp; pelvis[s, 0, 3] = walk[s, 0]
            pelvis[s, 1, 0] = sy * cp; pelvis[s, 1, 1] = cy; pelvis[s, 1, 2] = sy * sp; pelvis[s, 1, 3] = walk[s, 1]
            pelvis[s, 2, 0] = -sp; pelvis[s, 2, 1] = 0.0; pelvis[s, 2, 2] = cp; pelvis[s, 2, 3] = hip_height
            pelvis[s, 3, 0] = 0.0; pelvis[s, 3, 1] = 0.0; pelvis[s, 3, 2] = 0.0; pelvis[s, 3, 3] = 1.0
            for leg in range(2):
                cf = cos(feet_yaw[leg, s]); sf = sin(feet_yaw[leg, s])
                # Ry(-pitch) = [[cp, 0, -sp], [0, 1, 0], [sp, 0, cp]]
                poses[leg, s, 0, 0] = cp * cf; poses[leg, s, 0, 1] = -cp * sf; poses[leg, s, 0, 2] = -sp
                poses[leg, s, 1, 0] = sf; poses[leg, s, 1, 1] = cf; poses[leg, s, 1, 2] = 0.0
                poses[leg, s, 2, 0] = sp * cf; poses[leg, s, 2, 1] = -sp * sf; poses[leg, s, 2, 2] = cp
                rx = feet_in_walk[leg, s, 0]
                ry = feet_in_walk[leg, s, 1] - hip_y[leg]
                rz = feet_in_walk[leg, s, 2] - hip_height
                poses[leg, s, 0, 3] = cp * rx - sp * rz
                poses[leg, s, 1, 3] = ry
                poses[leg, s, 2, 3] = sp * rx + cp * rz
                poses[leg, s, 3, 0] = 0.0; poses[leg, s, 3, 1] = 0.0; poses[leg, s, 3, 2] = 0.0; poses[leg, s, 3, 3] = 1.0


def leg_torques(const double[:, :, ::1] pelvis, const double[::1] hip_y, const double[:, :, :, :, ::1] frames,
                const double[:, :, ::1] tau_legs, const double[:, ::1] wrench_o,
                const double[:, ::1] share, const double[:, :, ::1] cop, Py_ssize_t offset=0):
    """Leg joint torques with each foot's part of the ground wrench (references.leg_joint_torques).

    pelvis: (N, 4, 4); frames: (2, N, 8, 4, 4); tau_legs: (2, N, 6) each leg's RNEA joint torques;
    wrench_o: (N, 6) ground wrench, force then moment about the world origin; share (2, N) and
    cop (2, N, 2) from :func:`contact_split`. Foot i carries F_i = a_i F at p_i = (cop_i, 0)
    with the moment M_i = a_i (M_o - pbar x F) about p_i, pbar = sum a_k p_k, so the feet
    together give the whole wrench exactly; tau_j = tau_rnea_j - u_j . (M_i + (p_i - o_j) x F_i).
    Returns (2, N, 6) [N m]. Sample s of tau_legs, wrench_o, share, cop and the result is sample
    s + offset of pelvis and frames (no copy of a padded window).
    """
    cdef Py_ssize_t s, t, leg, j, r, n = share.shape[1]
    import numpy as np
    out_a = np.empty((2, n, 6))
    cdef double[:, :, ::1] out = out_a
    cdef double u[3], o[3], lx, ly, lz, fx, fy, fz, mx, my, mz, x, y, z, w, bx, by, px, py
    with nogil:
        for leg in range(2):
            for s in range(n):
                w = share[leg, s]
                t = s + offset
                if w == 0.0:  # off the ground, or carrying nothing: the RNEA torques
                    for j in range(6):
                        out[leg, s, j] = tau_legs[leg, s, j]
                    continue
                bx = 0.0; by = 0.0
                for r in range(2):
                    if share[r, s] != 0.0:
                        bx += share[r, s] * cop[r, s, 0]; by += share[r, s] * cop[r, s, 1]
                px = cop[leg, s, 0]; py = cop[leg, s, 1]
                fx = w * wrench_o[s, 0]; fy = w * wrench_o[s, 1]; fz = w * wrench_o[s, 2]
                # M_i = w (M_o - pbar x F), pbar = (bx, by, 0)
                mx = w * (wrench_o[s, 3] - by * wrench_o[s, 2])
                my = w * (wrench_o[s, 4] + bx * wrench_o[s, 2])
                mz = w * (wrench_o[s, 5] - (bx * wrench_o[s, 1] - by * wrench_o[s, 0]))
                for j in range(6):
                    x = frames[leg, t, j, 0, 2]; y = frames[leg, t, j, 1, 2]; z = frames[leg, t, j, 2, 2]
                    for r in range(3):
                        u[r] = pelvis[t, r, 0] * x + pelvis[t, r, 1] * y + pelvis[t, r, 2] * z
                    x = frames[leg, t, j, 0, 3]; y = frames[leg, t, j, 1, 3] + hip_y[leg]; z = frames[leg, t, j, 2, 3]
                    for r in range(3):
                        o[r] = pelvis[t, r, 0] * x + pelvis[t, r, 1] * y + pelvis[t, r, 2] * z + pelvis[t, r, 3]
                    lx = px - o[0]; ly = py - o[1]; lz = -o[2]
                    out[leg, s, j] = tau_legs[leg, s, j] - (
                        u[0] * (mx + ly * fz - lz * fy) + u[1] * (my + lz * fx - lx * fz) + u[2] * (mz + lx * fy - ly * fx))
    return out_a


def sole_corners(const double[:, :, ::1] feet_world, const double[:, :, ::1] corners_local,
                 double[:, :, :, ::1] corners, double[:, :, ::1] centers):
    """World sole corners (2, N, 4, 2) and centres (2, N, 2) from feet (2, N, 4) = x, y, z, yaw
    and each leg's sole corners in its foot frame (2, 4, 2)."""
    cdef Py_ssize_t s, leg, k, n = feet_world.shape[1]
    cdef double c, sn, cx, cy
    with nogil:
        for leg in range(2):
            for s in range(n):
                c = cos(feet_world[leg, s, 3]); sn = sin(feet_world[leg, s, 3])
                cx = 0.0; cy = 0.0
                for k in range(4):
                    corners[leg, s, k, 0] = (feet_world[leg, s, 0] + c * corners_local[leg, k, 0]
                                             - sn * corners_local[leg, k, 1])
                    corners[leg, s, k, 1] = (feet_world[leg, s, 1] + sn * corners_local[leg, k, 0]
                                             + c * corners_local[leg, k, 1])
                    cx += corners[leg, s, k, 0]; cy += corners[leg, s, k, 1]
                centers[leg, s, 0] = cx / 4.0; centers[leg, s, 1] = cy / 4.0


def zmp_multimass(const double[:, :, ::1] pos, const double[:, :, ::1] acc, const double[::1] masses, double g,
                  Py_ssize_t offset, double[:, ::1] out):
    """Eq. 4.3 (loop form of references.zmp_multimass): pos (M, B, 3) sampled with ``offset`` samples
    of padding before acc (N, B, 3); out (N, 2) [m]."""
    cdef Py_ssize_t s, b, n = acc.shape[0], nb = masses.shape[0]
    cdef double w, den, nx, ny
    with nogil:
        for s in range(n):
            den = 0.0; nx = 0.0; ny = 0.0
            for b in range(nb):
                w = masses[b] * (acc[s, b, 2] + g)
                den += w
                nx += w * pos[s + offset, b, 0] - masses[b] * acc[s, b, 0] * pos[s + offset, b, 2]
                ny += w * pos[s + offset, b, 1] - masses[b] * acc[s, b, 1] * pos[s + offset, b, 2]
            out[s, 0] = nx / den
            out[s, 1] = ny / den


def joint_load_stats(const double[:, :, ::1] dq, const double[:, :, ::1] tau, const double[:, :, ::1] avail,
                     const double[::1] wmax, const double[::1] tmax, const double[:, :, ::1] excess,
                     long[::1] where, double[::1] worst):
    """Worst joint speed ratio |w| / w_max, torque load |tau| / available, torque / stall and
    limit excess over (2, N, 6) arrays, in one pass. ``where`` gets the flat (leg, sample,
    joint) index of each, ``worst`` the value: [speed ratio, load, stall fraction, excess]."""
    cdef Py_ssize_t leg, s, j, n = dq.shape[1], flat
    cdef double v, a
    cdef int k
    with nogil:
        for k in range(4):
            worst[k] = -1.0
            where[k] = 0
        for leg in range(2):
            for s in range(n):
                for j in range(6):
                    flat = (leg * n + s) * 6 + j
                    v = fabs(dq[leg, s, j]) / wmax[j]
                    if v > worst[0]:
                        worst[0] = v; where[0] = flat
                    a = avail[leg, s, j]
                    v = fabs(tau[leg, s, j]) / (a if a > 1e-9 else 1e-9)
                    if v > worst[1]:
                        worst[1] = v; where[1] = flat
                    v = fabs(tau[leg, s, j]) / tmax[j]
                    if v > worst[2]:
                        worst[2] = v; where[2] = flat
                    v = excess[leg, s, j]
                    if v > worst[3]:
                        worst[3] = v; where[3] = flat


def rnea_inputs(const double[:, :, ::1] pelvis, const double[::1] yaw, double torso_pitch, const double[:, :, ::1] q,
                const long[:, ::1] leg_q_index, const long[:, ::1] leg_v_index, Py_ssize_t k, double dt):
    """Pinocchio configurations, velocities and accelerations over samples 0..n-1 of a window
    padded by k samples, by central differences over +/- k samples.

    pelvis: (M, 4, 4) = Rz(yaw) Ry(pitch) at (x, y, H); yaw: (M,) unwrapped; q: (2, M, 6).
    Free flyer (pinocchio's convention, pelvis coordinates): v = (R^T pdot, R^T w),
    a = (R^T pddot - w_l x v_l, R^T wdot), with w = (0, 0, yawdot); the quaternion (x, y, z, w)
    of Rz(yaw) Ry(pitch) is (-s_y s_p, c_y s_p, s_y c_p, c_y c_p) of the half angles.
    Returns qpin (N, nq), vpin, apin (N, nv) for the free flyer and the twelve leg joints
    (nq = 19, nv = 18: ``RobotModel``'s layout), and dq, ddq (2, N, 6), N = M - 2k.
    """
    cdef Py_ssize_t s, t, i, r, leg, j, n = pelvis.shape[0] - 2 * k
    import numpy as np
    qpin_a, vpin_a, apin_a = np.empty((n, 7 + 12)), np.empty((n, 6 + 12)), np.empty((n, 6 + 12))
    dq_a, ddq_a = np.empty((2, n, 6)), np.empty((2, n, 6))
    cdef double[:, ::1] qpin = qpin_a
    cdef double[:, ::1] vpin = vpin_a
    cdef double[:, ::1] apin = apin_a
    cdef double[:, :, ::1] dq = dq_a
    cdef double[:, :, ::1] ddq = ddq_a
    cdef double h1 = 1.0 / (2.0 * k * dt), h2 = 1.0 / ((k * dt) * (k * dt))
    cdef double pd[3], pdd[3], vl[3], wl[3], yd, ydd, hp = 0.5 * torso_pitch, hy
    with nogil:
        for s in range(n):
            t = s + k
            for r in range(3):
                pd[r] = (pelvis[t + k, r, 3] - pelvis[t - k, r, 3]) * h1
                pdd[r] = (pelvis[t + k, r, 3] - 2.0 * pelvis[t, r, 3] + pelvis[t - k, r, 3]) * h2
            yd = (yaw[t + k] - yaw[t - k]) * h1
            ydd = (yaw[t + k] - 2.0 * yaw[t] + yaw[t - k]) * h2
            for i in range(3):
                wl[i] = pelvis[t, 2, i] * yd  # R^T (0, 0, yd)
                vl[i] = pelvis[t, 0, i] * pd[0] + pelvis[t, 1, i] * pd[1] + pelvis[t, 2, i] * pd[2]
            vpin[s, 0] = vl[0]; vpin[s, 1] = vl[1]; vpin[s, 2] = vl[2]
            vpin[s, 3] = wl[0]; vpin[s, 4] = wl[1]; vpin[s, 5] = wl[2]
            for i in range(3):
                apin[s, i] = pelvis[t, 0, i] * pdd[0] + pelvis[t, 1, i] * pdd[1] + pelvis[t, 2, i] * pdd[2]
                apin[s, 3 + i] = pelvis[t, 2, i] * ydd
            apin[s, 0] -= wl[1] * vl[2] - wl[2] * vl[1]
            apin[s, 1] -= wl[2] * vl[0] - wl[0] * vl[2]
            apin[s, 2] -= wl[0] * vl[1] - wl[1] * vl[0]
            qpin[s, 0] = pelvis[t, 0, 3]; qpin[s, 1] = pelvis[t, 1, 3]; qpin[s, 2] = pelvis[t, 2, 3]
            hy = 0.5 * yaw[t]
            qpin[s, 3] = -sin(hy) * sin(hp)
            qpin[s, 4] = cos(hy) * sin(hp)
            qpin[s, 5] = sin(hy) * cos(hp)
            qpin[s, 6] = cos(hy) * cos(hp)
            for leg in range(2):
                for j in range(6):
                    dq[leg, s, j] = (q[leg, t + k, j] - q[leg, t - k, j]) * h1
                    ddq[leg, s, j] = (q[leg, t + k, j] - 2.0 * q[leg, t, j] + q[leg, t - k, j]) * h2
                    qpin[s, leg_q_index[leg, j]] = q[leg, t, j]
                    vpin[s, leg_v_index[leg, j]] = dq[leg, s, j]
                    apin[s, leg_v_index[leg, j]] = ddq[leg, s, j]
    return qpin_a, vpin_a, apin_a, dq_a, ddq_a


cdef inline void _clip_to_sole(const double[:, :, ::1] feet, const double[:, ::1] box, Py_ssize_t leg, Py_ssize_t s,
                               double px, double py, double* out) nogil:
    """The point of the sole rectangle ``box[leg]`` (x min, x max, y min, y max, foot frame) of
    foot ``leg`` at sample ``s`` nearest to (px, py) (world)."""
    cdef double c = cos(feet[leg, s, 3]), sn = sin(feet[leg, s, 3])
    cdef double dx = px - feet[leg, s, 0], dy = py - feet[leg, s, 1]
    cdef double lx = _clip(c * dx + sn * dy, box[leg, 0], box[leg, 1])
    cdef double ly = _clip(-sn * dx + c * dy, box[leg, 2], box[leg, 3])
    out[0] = feet[leg, s, 0] + c * lx - sn * ly
    out[1] = feet[leg, s, 1] + sn * lx + c * ly



ctypedef struct _Sole:
    # one foot's sole rectangle: its frame's origin and yaw (cos, sin) in the world, and its
    # bounds in that frame (x min, x max, y min, y max)
    double x, y, c, s
    double box[4]


cdef inline _Sole _sole_of(const double[:, :, ::1] feet, const double[:, ::1] box, Py_ssize_t leg,
                           Py_ssize_t s) nogil:
    cdef _Sole out
    cdef int i
    out.x = feet[leg, s, 0]; out.y = feet[leg, s, 1]; out.c = cos(feet[leg, s, 3]); out.s = sin(feet[leg, s, 3])
    for i in range(4):
        out.box[i] = box[leg, i]
    return out


cdef inline bint _ray_in_sole(const _Sole* sole, const double* z, double ux, double uy, double* t_in,
                              double* t_out) nogil:
    """The chord [t_in, t_out] (t >= 0) of the ray z + t u inside the sole (slab method in the
    foot frame); False when the ray misses it."""
    cdef double o[2], d[2]
    cdef double lo = 0.0, hi = INFINITY, a, b, tmp
    cdef int axis
    o[0] = sole.c * (z[0] - sole.x) + sole.s * (z[1] - sole.y)
    o[1] = -sole.s * (z[0] - sole.x) + sole.c * (z[1] - sole.y)
    d[0] = sole.c * ux + sole.s * uy
    d[1] = -sole.s * ux + sole.c * uy
    for axis in range(2):
        if fabs(d[axis]) < 1e-15:
            if o[axis] < sole.box[2 * axis] - 1e-12 or o[axis] > sole.box[2 * axis + 1] + 1e-12:
                return False
            continue
        a = (sole.box[2 * axis] - o[axis]) / d[axis]
        b = (sole.box[2 * axis + 1] - o[axis]) / d[axis]
        if a > b:
            tmp = a; a = b; b = tmp
        lo = fmax(lo, a); hi = fmin(hi, b)
    if lo > hi + 1e-12:
        return False
    t_in[0] = lo; t_out[0] = fmax(lo, hi)
    return True


cdef inline int _sole_cone(const _Sole* sole, const double* z, double rx, double ry, double* iv) nogil:
    """The angles (from the unit direction r, counter-clockwise, in [-pi, pi]) under which the
    sole is seen from z, as intervals iv[0..1], iv[2..3]: the whole turn when z is on it; two
    when the cone contains the direction opposite r (it is cut at +/- pi). Returns how many."""
    cdef double lx, ly, wx, wy, ang, lo = INFINITY, hi = -INFINITY, pos_lo = INFINITY, neg_hi = -INFINITY
    cdef int i
    lx = sole.c * (z[0] - sole.x) + sole.s * (z[1] - sole.y)
    ly = -sole.s * (z[0] - sole.x) + sole.c * (z[1] - sole.y)
    if sole.box[0] <= lx <= sole.box[1] and sole.box[2] <= ly <= sole.box[3]:
        iv[0] = -M_PI; iv[1] = M_PI
        return 1
    for i in range(4):
        lx = sole.box[0] if i % 3 == 0 else sole.box[1]
        ly = sole.box[2] if i < 2 else sole.box[3]
        wx = sole.x + sole.c * lx - sole.s * ly - z[0]
        wy = sole.y + sole.s * lx + sole.c * ly - z[1]
        ang = atan2(rx * wy - ry * wx, rx * wx + ry * wy)
        lo = fmin(lo, ang); hi = fmax(hi, ang)
        if ang >= 0.0:
            pos_lo = fmin(pos_lo, ang)
        else:
            neg_hi = fmax(neg_hi, ang)
    if hi - lo < M_PI:  # a convex sole not containing z is seen under less than half a turn
        iv[0] = lo; iv[1] = hi
        return 1
    iv[0] = pos_lo; iv[1] = M_PI  # across the direction opposite r
    iv[2] = -M_PI; iv[3] = neg_hi
    return 2


cdef inline bint _split_through(const _Sole* sole0, const _Sole* sole1, const double* z, const double* want0,
                                const double* want1, double* p0, double* p1, double* lam) nogil:
    """A split that puts the ZMP z exactly on the segment p0 p1 with each end in its own sole:
    the segment through z whose direction is nearest the wanted one (want0 - want1), each end
    the point of its sole's chord nearest the wanted centre of pressure. False when no line
    through z meets both soles on either side of it (z outside their hull)."""
    cdef double rx = want0[0] - want1[0], ry = want0[1] - want1[1], r = sqrt(rx * rx + ry * ry)
    cdef double lo, hi, t, th = INFINITY, ux, uy, a_in, a_out, b_in, b_out, ta, tb
    cdef double iv0[4], iv1[4]
    cdef int n0, n1, i, j
    if r <= 0.0:
        return False
    rx /= r; ry /= r
    n0 = _sole_cone(sole0, z, rx, ry, iv0)
    n1 = _sole_cone(sole1, z, -rx, -ry, iv1)  # the ray's other half: sole 1 seen along -u
    for i in range(n0):  # the direction nearest r that sees sole 0 ahead and sole 1 behind
        for j in range(n1):
            lo = fmax(iv0[2 * i], iv1[2 * j]); hi = fmin(iv0[2 * i + 1], iv1[2 * j + 1])
            if lo <= hi:
                t = _clip(0.0, lo, hi)
                if fabs(t) < fabs(th):
                    th = t
    if th == INFINITY:
        return False
    ux = cos(th) * rx - sin(th) * ry; uy = sin(th) * rx + cos(th) * ry
    if not _ray_in_sole(sole0, z, ux, uy, &a_in, &a_out) or not _ray_in_sole(sole1, z, -ux, -uy, &b_in, &b_out):
        return False
    ta = _clip((want0[0] - z[0]) * ux + (want0[1] - z[1]) * uy, a_in, a_out)
    tb = _clip(-((want1[0] - z[0]) * ux + (want1[1] - z[1]) * uy), b_in, b_out)
    p0[0] = z[0] + ta * ux; p0[1] = z[1] + ta * uy
    p1[0] = z[0] - tb * ux; p1[1] = z[1] - tb * uy
    lam[0] = tb / (ta + tb) if ta + tb > 0.0 else 0.5
    return True


def contact_split(const double[:, ::1] zmp, const double[:, :, ::1] feet, const double[:, ::1] box,
                  const double[:, :, ::1] centers, const unsigned char[:, ::1] contact, double[:, ::1] share,
                  double[:, :, ::1] cop):
    """The ground wrench split between the feet (the rule of kinematics/dynamics.py; loop form
    of references.contact_split): ``share`` (2, N) of the force each foot carries and ``cop``
    (2, N, 2) where [m, world x-y]; NaN for a foot off the ground.

    zmp: (N, 2) of the whole wrench; feet: (2, N, 4) x, y, z, yaw; box: (2, 4) each leg's sole
    rectangle in its foot frame (x min, x max, y min, y max); centers: (2, N, 2) sole centres."""
    cdef Py_ssize_t s, leg, n = zmp.shape[0]
    cdef double dx, dy, dd, lam, zx, zy, ex, ey, p0[2], p1[2], w0[2], w1[2], zz[2]
    cdef _Sole sole0, sole1
    cdef bint moved
    with nogil:
        for s in range(n):
            zx = zmp[s, 0]; zy = zmp[s, 1]
            if contact[0, s] and contact[1, s]:
                if zx != zx or zy != zy:  # no vertical force: between the sole centres
                    zx = 0.5 * (centers[0, s, 0] + centers[1, s, 0]); zy = 0.5 * (centers[0, s, 1] + centers[1, s, 1])
                dx = centers[0, s, 0] - centers[1, s, 0]
                dy = centers[0, s, 1] - centers[1, s, 1]
                dd = dx * dx + dy * dy
                lam = _clip(((zx - centers[1, s, 0]) * dx + (zy - centers[1, s, 1]) * dy) / dd, 0.0, 1.0) if dd > 0 else 0.5
                # both pressure centres move from their sole centres by the ZMP's offset from the
                # point of the centre line it splits at, inside their soles
                ex = zx - (lam * centers[0, s, 0] + (1.0 - lam) * centers[1, s, 0])
                ey = zy - (lam * centers[0, s, 1] + (1.0 - lam) * centers[1, s, 1])
                _clip_to_sole(feet, box, 0, s, centers[0, s, 0] + ex, centers[0, s, 1] + ey, p0)
                _clip_to_sole(feet, box, 1, s, centers[1, s, 0] + ex, centers[1, s, 1] + ey, p1)
                moved = (fabs(p0[0] - centers[0, s, 0] - ex) > 1e-12 or fabs(p0[1] - centers[0, s, 1] - ey) > 1e-12
                         or fabs(p1[0] - centers[1, s, 0] - ex) > 1e-12 or fabs(p1[1] - centers[1, s, 1] - ey) > 1e-12)
                if moved:
                    # a sole edge held one back: the segment through the ZMP nearest the wanted one,
                    # or (the ZMP outside the feet's hull) the split nearest it between the held points
                    w0[0] = centers[0, s, 0] + ex; w0[1] = centers[0, s, 1] + ey
                    w1[0] = centers[1, s, 0] + ex; w1[1] = centers[1, s, 1] + ey
                    sole0 = _sole_of(feet, box, 0, s)
                    sole1 = _sole_of(feet, box, 1, s)
                    zz[0] = zx; zz[1] = zy
                    if not _split_through(&sole0, &sole1, zz, w0, w1, p0, p1, &lam):
                        dx = p0[0] - p1[0]; dy = p0[1] - p1[1]
                        dd = dx * dx + dy * dy
                        if dd > 0:
                            lam = _clip(((zx - p1[0]) * dx + (zy - p1[1]) * dy) / dd, 0.0, 1.0)
                share[0, s] = lam
                share[1, s] = 1.0 - lam
                cop[0, s, 0] = p0[0]; cop[0, s, 1] = p0[1]
                cop[1, s, 0] = p1[0]; cop[1, s, 1] = p1[1]
            else:
                for leg in range(2):
                    if contact[leg, s]:  # the one foot down carries it all, at the ZMP
                        share[leg, s] = 1.0
                        if zx != zx or zy != zy:
                            zx = centers[leg, s, 0]; zy = centers[leg, s, 1]
                        cop[leg, s, 0] = zx; cop[leg, s, 1] = zy
                    else:
                        share[leg, s] = 0.0
                        cop[leg, s, 0] = NAN; cop[leg, s, 1] = NAN
