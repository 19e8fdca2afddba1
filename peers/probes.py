"""fvp's probes (src/probes.rs, docs/method.md section 5) evaluated on another code's particles.

The definitions are fvp's, so that a peer's series mean what fvp's mean:

- pressure sensor, on a face of the tank (moved onto the face as the lattice snaps it, round(L / D) D):
  `wall_surface` (fvp's default): the pressures of the face's own wall particles (the first layer, D/2
  behind the face, whose lattice cell in front is open; a particle at a convex edge or corner stands for
  neither face unless the face has no other), interpolated bilinearly over the face between their centres
  (the nearest one where no corner is present) and averaged over the part of the sensor disc that lies
  on the face (16 points on the segment in 2D, 4 rings of 12 in 3D). `fluid_kernel`: the Shepard
  interpolation sum W_j p_j / sum W_j of the fluid pressure at c + 1.5 D n, Wendland C2 with h = D
  (support 2 D). 0 Pa when nothing is in range. A peer whose walls carry no pressure reads every
  `wall_surface` sensor with `fluid_kernel` (`fluid_sensors`).
- level gauge: its vertical line's fluid fraction phi = min(1, sum_j D^dim W(|x_j - (x, y, z)|))
  (sampled every D/8 from 2 D below the floor) over the fluid of the bodies that touch the floor (bodies
  linked by gaps below 2 D; touching with a particle below D); the footprint is the kernel's support (the
  strip |x_j - x| < 2 D in 2D, the disc of radius 2 D around (x, y) in 3D, where `y_m` is required). 0
  when dry. The probe's `estimator` says how air on the line counts: `wetted`, the integral of phi (the
  wetted length); `depth` (fvp's default), the same with the air the water encloses counted as water.
  When the line has air between water (a sample with phi < 1/2 between samples with phi >= 1/2), a
  fluid-fraction grid of cells D/2 over the floor bodies' bounding box widened by 2 D (the same kernel
  sum at the cell centres) is flooded from its boundary through the cells with phi < 1/2 that no fixed
  particle makes solid (a fixed particle fills the cells whose centres lie within D/2 of it on every
  axis); the air the flood does not reach is enclosed. On the line, the enclosed samples with phi < 1/2
  count 1, and so do the samples outwards from each such run while phi does not fall (the kernel's
  smearing of the cavity's edge); the rest count phi. The grid is built once per state, only when a
  `depth` gauge needs it.
- front: the fluid below 7 D split into bodies (particles within 2 D connected); the largest body (the
  farther-reaching on a tie); the largest x . e over its particles below 3 D, plus D/2, minus start . e
  (`start_m`, default the origin; `direction`, default +x; the older `origin_m` is start = origin_m e).
  0 when no particle of that body is near the floor.

Positions are in the peer's axes with the vertical last: (x, z) in 2D, (x, y, z) in 3D; probe positions
are fvp's (x, y, z). The peer's walls must lie on fvp's lattice (cells of size D from the tank's inner
corner, first layer centred D/2 outside each face), as peers/pysph_case.py lays them.
"""

import math

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

FRONT_BAND_OVER_SPACING = 3.0
CONNECTED_GAP_OVER_SPACING = 2.0
KERNEL_SUPPORT_OVER_SPACING = 2.0
FLUID_POINT_OVER_SPACING = 1.5
FLOOR_CONTACT_OVER_SPACING = 1.0
GAUGE_STEP_OVER_SPACING = 0.125
POSITION_TOLERANCE_M = 1e-3


def units(probe):
    return "Pa" if probe["kind"] == "pressure" else "m"


def column(probe):
    return f"{probe['name']}_{units(probe).replace('/', 'p')}"


def _full(v, dim):
    """A peer's vector as fvp's (x, y, z) (y = 0 in 2D)."""
    v = np.asarray(v, dtype=float)
    return v if dim == 3 else np.array([v[0], 0.0, v[1]])


def _unit(v):
    return np.asarray(v, dtype=float) / np.linalg.norm(v)


def wendland(q):
    """The Wendland C2 kernel's shape at q = r / h (support q < 2), without its normalisation; the fourth
    power as two squarings, as Rust's powi(4) rounds it."""
    q = np.asarray(q, dtype=float)
    t = 1.0 - 0.5 * q
    t2 = t * t
    return np.where(q < 2.0, t2 * t2 * (2.0 * q + 1.0), 0.0)


def _sequential_sum(v, axis=-1):
    """The sum of v along axis added left to right from 0, as a Rust loop adds it (numpy's sum pairs)."""
    v = np.asarray(v, dtype=float)
    if v.shape[axis] == 0:
        return np.sum(v, axis=axis)
    return np.take(np.cumsum(v, axis=axis), -1, axis=axis)


def wendland_volume_factor(dim):
    """The normalisation for h = D times the particle volume D^dim."""
    return 7.0 / (4.0 * math.pi) if dim == 2 else 21.0 / (16.0 * math.pi)


def disc_points(r, three):
    """A quadrature of the disc of radius r in the face's coordinates (u, v, weight)."""
    if not three:
        n = 16
        return [(r * (2.0 * (k + 0.5) / n - 1.0), 0.0, 1.0 / n) for k in range(n)]
    rings, per = 4, 12
    out = []
    for m in range(rings):
        rho = r * math.sqrt((m + 0.5) / rings)
        for j in range(per):
            a = 2.0 * math.pi * (j + 0.5 * (m % 2)) / per
            out.append((rho * math.cos(a), rho * math.sin(a), 1.0 / (rings * per)))
    return out


def surface_taps(walls, sites, centre, normal, radius, d, three):
    """{wall index: weight} of a `wall_surface` sensor (weights summing to 1), as fvp's surface_taps;
    `walls` are fvp (x, y, z) positions, `sites` the set of their lattice cells."""
    axis = int(np.argmax(np.abs(normal)))
    side = int(np.sign(normal[axis]))
    axes = [0, 1, 2] if three else [0, 2]
    along = [b for b in axes if b != axis]
    layer = centre[axis] - side * 0.5 * d

    def key_of(c):
        return tuple(c[along[k]] if k < len(along) else 0 for k in range(2))

    on_face, nodes, edges = set(), {}, {}
    for i, x in enumerate(walls):
        if abs(x[axis] - layer) > 1e-3 * d:
            continue
        c = [int(math.floor(v / d)) for v in x]

        def is_open(a, s, c=c):
            q = list(c)
            q[a] += s
            return tuple(q) not in sites

        if not is_open(axis, side):
            continue
        on_face.add(key_of(c))
        sides_open = sum(is_open(a, -1) + is_open(a, 1) for a in axes)
        (edges if sides_open > 1 else nodes)[key_of(c)] = i
    if not nodes:
        nodes = edges
    weights = {}
    for u, v, w in disc_points(radius, three):
        offsets = (u, v)
        x = [centre[b] + offsets[k] for k, b in enumerate(along)]
        own = tuple(int(math.floor(x[k] / d)) if k < len(x) else 0 for k in range(2))
        if own not in on_face:
            continue  # this part of the disc is off the face
        corners = [((0, 0), 1.0)]
        for k, c in enumerate(x):
            s = c / d - 0.5
            k0 = math.floor(s)
            f = s - k0
            nxt = []
            for lo, wt in corners:
                a, b = list(lo), list(lo)
                a[k], b[k] = k0, k0 + 1
                nxt += [(tuple(a), wt * (1.0 - f)), (tuple(b), wt * f)]
            corners = nxt
        present = [(nodes[key], wt) for key, wt in corners if key in nodes and wt > 0.0]
        if not present and nodes:
            here = (x[0] if x else 0.0, x[1] if len(x) > 1 else 0.0)
            key = min(nodes, key=lambda k: (sum(((k[j] + 0.5) * d - here[j]) ** 2 for j in range(2)), k))
            present = [(nodes[key], 1.0)]
        total = sum(wt for _, wt in present)
        for i, wt in present:
            weights[i] = weights.get(i, 0.0) + w * wt / total
    total = sum(weights.values())
    return {i: w / total for i, w in weights.items() if w > 0.0}


def snap_to_tank(centre, normal, tank, d, name):
    """The sensor centre moved onto the tank face it sits on, as the lattice snaps the face (fvp's
    `snap`); refuses a sensor on no tank face or facing into it."""
    centre = np.array(centre, dtype=float)
    axis = int(np.argmax(np.abs(normal)))
    side = np.sign(normal[axis])
    face = 0.0 if side > 0 else tank[axis]
    # Rounded half away from zero, as Rust's f64::round (Python's round() rounds 80.5 to 80).
    snapped = max(math.floor(face / d + 0.5), 1) * d if side < 0 else 0.0
    if min(abs(centre[axis] - face), abs(centre[axis] - snapped)) > POSITION_TOLERANCE_M:
        raise ValueError(f"probe `{name}`: centre_m = {list(centre)} lies on no tank face with its normal "
                         f"{list(normal)} pointing into the water")
    centre[axis] = snapped
    return centre


class Sensor:
    def __init__(self, probe, dim, d, walls, tank, fluid_side):
        three = dim == 3
        normal = _unit(probe["normal"])
        if not three:
            normal = _unit([normal[0], 0.0, normal[2]])
        self.centre = snap_to_tank(probe["centre_m"], normal, tank, d, probe["name"])
        if not three:
            self.centre[1] = 0.0
        self.estimator = probe.get("estimator", "wall_surface")
        if fluid_side and self.estimator == "wall_surface":
            self.estimator = "fluid_kernel"
        self.d, self.dim = d, dim
        point = self.centre + FLUID_POINT_OVER_SPACING * d * normal
        self.point = point if three else point[[0, 2]]
        full = np.array([_full(w, dim) for w in walls])
        sites = {tuple(int(math.floor(v / d)) for v in x) for x in full}
        taps = surface_taps(full, sites, self.centre, normal, 0.5 * probe["diameter_m"], d, three)
        self.taps = np.array(sorted(taps), dtype=int)
        self.weights = np.array([taps[i] for i in self.taps])

    def read(self, fluid_pos, fluid_p, wall_p):
        if self.estimator == "wall_surface":
            return float(self.weights @ wall_p[self.taps]) if len(self.taps) else 0.0
        r = np.linalg.norm(fluid_pos - self.point, axis=1)
        near = r < KERNEL_SUPPORT_OVER_SPACING * self.d
        if not near.any():
            return 0.0
        w = wendland(r[near] / self.d)
        return float(w @ fluid_p[near] / w.sum()) if w.sum() > 0 else 0.0


def _bodies(pos, gap):
    n = len(pos)
    pairs = cKDTree(pos).query_pairs(gap, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def floor_fluid(pos, d):
    """The fluid of the bodies that touch the floor."""
    if len(pos) == 0:
        return pos
    label = _bodies(pos, CONNECTED_GAP_OVER_SPACING * d)
    touching = np.unique(label[pos[:, -1] < FLOOR_CONTACT_OVER_SPACING * d])
    return pos[np.isin(label, touching)]


LEVEL_ESTIMATORS = ("depth", "wetted")
AIR_CELL_OVER_SPACING = 0.5


def level_estimator(probe):
    """The gauge's `estimator`, fvp's default `depth`; an unknown one is refused, as fvp refuses it."""
    e = probe.get("estimator", "depth")
    if e not in LEVEL_ESTIMATORS:
        raise ValueError(f"probe `{probe['name']}`: estimator = {e!r}: a level gauge reads "
                         f"{' or '.join(LEVEL_ESTIMATORS)}")
    return e


def _gauge_point(probe, dim):
    """The gauge's line as a point in the peer's axes without its height: (x,) in 2D, (x, y) in 3D."""
    if dim == 3:
        if probe.get("y_m") is None:
            raise ValueError(f"probe `{probe['name']}`: a 3D level gauge needs y_m")
        return (probe["x_m"], probe["y_m"])
    return (probe["x_m"],)


class EnclosedAir:
    """The air the water encloses in one state (fvp's `EnclosedAir::of`, src/probes/air.rs): a grid of
    cells D/2 over the bounding box of `water` (the fluid of the bodies touching the floor) widened by the
    kernel's support 2 D; its fluid fraction sum_j D^dim W at the cell centres over `water`; the cells
    whose centres lie within D/2 of a `fixed` particle (walls, obstacles, the gate) on every axis are
    solid; the cells neither solid nor of fraction >= 1/2 are air, flooded from the grid's boundary
    through shared faces; the air the flood does not reach is enclosed. Positions in the peer's axes."""

    def __init__(self, water, fixed, d, dim):
        water = np.asarray(water, dtype=float).reshape(-1, dim)
        fixed = np.asarray(fixed, dtype=float).reshape(-1, dim)
        reach = KERNEL_SUPPORT_OVER_SPACING * d
        self.cell = cell = AIR_CELL_OVER_SPACING * d
        if len(water) == 0:
            self.enclosed = None
            return
        self.lo = lo = (water - reach).min(axis=0)
        hi = (water + reach).max(axis=0)
        self.dims = dims = np.maximum(np.ceil((hi - lo) / cell), 1.0).astype(np.int64)
        phi = np.zeros(int(np.prod(dims)))
        solid = np.zeros(len(phi), dtype=bool)
        factor = wendland_volume_factor(dim)
        # The cells within the support of each particle, added particle after particle as fvp adds them
        # (in chunks of particles, to bound the memory in 3D).
        chunk = 4096 if dim == 2 else 256
        for s in range(0, len(water), chunk):
            idx, ok, delta = self._cells(water[s:s + chunk], reach)
            r2 = delta[0] ** 2
            for k in range(1, dim):
                r2 = r2 + delta[k] ** 2
            w = factor * wendland(np.sqrt(r2) / d)
            np.add.at(phi, idx[ok], w[ok])
        for s in range(0, len(fixed), chunk):
            idx, ok, delta = self._cells(fixed[s:s + chunk], 0.5 * d)
            for k in range(dim):
                ok &= np.abs(delta[k]) < 0.5 * d
            solid[idx[ok]] = True
        air = (~solid & (phi < 0.5)).reshape(tuple(dims[::-1])).transpose()
        label, _ = ndimage.label(air)
        edge = np.zeros(air.shape, dtype=bool)
        for k in range(dim):
            sl = [slice(None)] * dim
            sl[k] = 0
            edge[tuple(sl)] = True
            sl[k] = -1
            edge[tuple(sl)] = True
        open_labels = np.unique(label[edge & air])
        self.enclosed = air & ~np.isin(label, open_labels)

    def _cells(self, x, r):
        """For every point of x, the cells within r of it along every axis (fvp's `span`), as arrays of
        shape (points, cells along axis 0, cells along axis 1, ...): the flat indices (axis 0 fastest), a
        mask of the cells that exist, and per axis the cell centres' coordinate minus the point's."""
        lo, dims, cell = self.lo, self.dims, self.cell
        n, dim = x.shape
        a = np.maximum(np.floor((x - r - lo) / cell), 0.0).astype(np.int64)
        b = np.minimum(np.maximum(np.ceil((x + r - lo) / cell), 0.0).astype(np.int64), dims)
        span = np.arange(int(np.ceil(2.0 * r / cell)) + 2)
        flat = np.zeros((n,) + (1,) * dim, dtype=np.int64)
        ok = np.ones((n,) + (1,) * dim, dtype=bool)
        delta = []
        stride = 1
        for k in range(dim):
            shape = [n] + [1] * dim
            shape[k + 1] = len(span)
            c = a[:, k, None] + span[None, :]
            inside = c < b[:, k, None]
            delta.append((lo[k] + (c + 0.5) * cell - x[:, k, None]).reshape(shape))
            flat = flat + (np.where(inside, c, 0) * stride).reshape(shape)
            ok = ok & inside.reshape(shape)
            stride *= int(dims[k])
        return flat, ok, delta

    def holds(self, points):
        """Whether each of the points (rows in the peer's axes) lies in enclosed air."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        out = np.zeros(len(points), dtype=bool)
        if self.enclosed is None:
            return out
        v = (points - self.lo) / self.cell
        inside = np.all((v >= 0.0) & (v < self.dims), axis=1)
        c = v[inside].astype(np.int64)
        out[inside] = self.enclosed[tuple(c.T)]
        return out


def enclosed_air_of(floor, fixed, d, dim):
    """A function that builds the state's EnclosedAir on its first call and returns it on every call (fvp
    builds the grid only in a step where a `depth` gauge's line has air between water)."""
    cache = []

    def get():
        if not cache:
            cache.append(EnclosedAir(floor, fixed, d, dim))
        return cache[0]

    return get


class Line:
    """A gauge's vertical line (fvp's `Line::of`): phi = min(1, sum_j D^dim W) at the samples every D/8
    from 2 D below the floor to 2 D above the highest particle of its footprint, from the fluid `floor`
    of the bodies touching the floor."""

    def __init__(self, floor, probe, dim, d):
        reach = KERNEL_SUPPORT_OVER_SPACING * d
        self.point = _gauge_point(probe, dim)
        self.step = step = GAUGE_STEP_OVER_SPACING * d
        self.z0 = z0 = -reach
        lateral2 = (floor[:, 0] - self.point[0]) ** 2
        if dim == 3:
            lateral2 = lateral2 + (floor[:, 1] - self.point[1]) ** 2
        sel = lateral2 < reach * reach
        if not sel.any():
            self.phi = np.zeros(0)
            return
        l2, z = lateral2[sel], floor[sel, -1]
        n = max(1, int(math.ceil((z.max() + reach - z0) / step)))
        self.zs = z0 + (np.arange(n) + 0.5) * step
        r = np.sqrt((self.zs[:, None] - z[None, :]) ** 2 + l2[None, :])
        self.phi = np.minimum(_sequential_sum(wendland_volume_factor(dim) * wendland(r / d), axis=1), 1.0)

    def wetted_length(self):
        return float(_sequential_sum(self.phi) * self.step)

    def has_air_below_water(self):
        """Whether samples with phi < 1/2 lie between samples with phi >= 1/2."""
        water = np.flatnonzero(self.phi >= 0.5)
        return len(water) > 0 and bool((self.phi[water[0]:water[-1]] < 0.5).any())

    def enclosed(self, air):
        """Per sample, whether it is air (phi < 1/2) that `air` (an EnclosedAir) holds."""
        if len(self.phi) == 0:
            return np.zeros(0, dtype=bool)
        points = np.column_stack([np.full(len(self.zs), c) for c in self.point] + [self.zs])
        return (self.phi < 0.5) & air.holds(points)

    def depth(self, core):
        """The integral of phi with 1 at the samples `core` (enclosed air) and outwards from each of them
        while phi does not fall (the kernel's smearing of the cavity's edge)."""
        phi, n = self.phi, len(self.phi)
        full = core.copy()
        for s in np.flatnonzero(core):
            k = s
            while k > 0 and not core[k - 1] and phi[k - 1] >= phi[k]:
                k -= 1
                full[k] = True
            k = s
            while k + 1 < n and not core[k + 1] and phi[k + 1] >= phi[k]:
                k += 1
                full[k] = True
        return float(_sequential_sum(np.where(full, 1.0, phi)) * self.step)


def level(floor, probe, dim, d, air=None):
    """The gauge's reading from the fluid `floor` of the bodies touching the floor: its `estimator`
    (`depth` by default, `wetted`). `air` is a function returning the state's EnclosedAir
    (enclosed_air_of), called only when a `depth` gauge's line has air between water; a depth gauge
    without it is refused."""
    line = Line(floor, probe, dim, d)
    if level_estimator(probe) == "depth" and line.has_air_below_water():
        if air is None:
            raise ValueError(f"probe `{probe['name']}`: a `depth` gauge needs the state's fixed "
                             "particles (air=enclosed_air_of(...))")
        return line.depth(line.enclosed(air()))
    return line.wetted_length()


def front(pos, probe, dim, d):
    e3 = _unit(probe.get("direction", [1.0, 0.0, 0.0]))
    if probe.get("start_m") is not None:
        start3 = np.asarray(probe["start_m"], dtype=float)
    else:
        start3 = probe.get("origin_m", 0.0) * e3
    e = e3 if dim == 3 else _unit(e3[[0, 2]])
    start = start3 if dim == 3 else start3[[0, 2]]
    band = FRONT_BAND_OVER_SPACING * d
    gap = CONNECTED_GAP_OVER_SPACING * d
    # Connectivity is followed in the slab below band + 2 gap, as fvp does.
    slab = pos[pos[:, -1] < band + 2.0 * gap]
    if len(slab) == 0:
        return 0.0
    label = _bodies(slab, gap)
    s = slab @ e
    sizes = np.bincount(label)
    reach = np.full(len(sizes), -np.inf)
    np.maximum.at(reach, label, s)
    # The largest body, the farther-reaching on a tie.
    body = max(range(len(sizes)), key=lambda b: (sizes[b], reach[b]))
    near = (label == body) & (slab[:, -1] < band)
    if not near.any():
        return 0.0
    return float(s[near].max() + 0.5 * d - start @ e)


class Sampler:
    """The probes sampled on a uniform grid (k * interval, k = 1, 2, ...): the sensors' pressures and
    the fluid positions interpolated linearly between the steps that bracket each grid time; gauges
    and the front are evaluated on the stored positions when the file is written. `tank` is the tank's
    inner box (length, width, height, m; fvp's axes). The `walls` are the fixed particles of the depth
    gauges' enclosed-air grid; moving solids (a gate) join them where `add` is given them."""

    def __init__(self, probes, dim, d, interval, end, walls, n_fluid, tank, fluid_sensors=False):
        self.probes, self.dim, self.d, self.interval = probes, dim, d, interval
        self.sensors = {
            i: Sensor(p, dim, d, walls, tank, fluid_sensors)
            for i, p in enumerate(probes)
            if p["kind"] == "pressure"
        }
        for p in probes:
            if p["kind"] == "level":
                level_estimator(p)
                _gauge_point(p, dim)
        self.walls = np.asarray(walls, dtype=float).reshape(-1, dim)
        self.n = int(round(end / interval))
        self.pressure = np.zeros((self.n, len(self.sensors)))
        self.pos = np.zeros((self.n, n_fluid, dim), dtype=np.float32)
        self.solids = [None] * self.n
        self.count = 0
        self.prev = None

    def estimators(self):
        return {self.probes[i]["name"]: s.estimator for i, s in self.sensors.items()}

    def add(self, t, pos, fluid_p, wall_p, solids=None):
        """Takes the state at time t; returns (ok, why) with ok False once the state is not finite.
        `solids`: the positions of moving fixed particles (a gate still in the water's reach) at t, solid
        in the depth gauges' grid; the same particles in the same order as at the previous call, or
        None (then none at the grid times between the two calls)."""
        if not (np.isfinite(pos).all() and np.isfinite(fluid_p).all()):
            return False, "non-finite positions or pressures"
        p = np.array([s.read(pos, fluid_p, wall_p) for s in self.sensors.values()])
        cur = (t, p, pos.copy(), None if solids is None else np.array(solids, dtype=float))
        if self.prev is not None:
            t0, p0, x0, s0 = self.prev
            s1 = cur[3]
            while self.count < self.n:
                tg = (self.count + 1) * self.interval
                if tg > t + 1e-9 * self.interval:
                    break
                w = (tg - t0) / (t - t0)
                self.pressure[self.count] = p0 + w * (p - p0)
                self.pos[self.count] = x0 + w * (pos - x0)
                if s0 is not None and s1 is not None and s0.shape == s1.shape:
                    self.solids[self.count] = s0 + w * (s1 - s0)
                self.count += 1
        self.prev = cur
        return True, None

    def last_time(self):
        return self.count * self.interval

    def values_at(self, pos, solids=None):
        """The gauges and fronts on one set of fluid positions (and of moving solids besides the walls),
        {probe index: value}."""
        out = {}
        floor = air = None
        for i, p in enumerate(self.probes):
            if p["kind"] == "level":
                if floor is None:
                    floor = floor_fluid(pos, self.d)
                    fixed = self.walls if solids is None else np.concatenate([self.walls, solids])
                    air = enclosed_air_of(floor, fixed, self.d, self.dim)
                out[i] = level(floor, p, self.dim, self.d, air)
            elif p["kind"] == "front":
                out[i] = front(pos, p, self.dim, self.d)
        return out

    def write_csv(self, path):
        cols = [column(p) for p in self.probes]
        values = np.zeros((self.count, len(self.probes)))
        for j, i in enumerate(self.sensors):
            values[:, i] = self.pressure[: self.count, j]
        for k in range(self.count):
            for i, v in self.values_at(self.pos[k].astype(float), self.solids[k]).items():
                values[k, i] = v
        with open(path, "w") as f:
            f.write("time_s," + ",".join(cols) + "\n")
            for k in range(self.count):
                f.write(f"{(k + 1) * self.interval:.7f}")
                f.write("".join(f",{v:.6e}" for v in values[k]))
                f.write("\n")
