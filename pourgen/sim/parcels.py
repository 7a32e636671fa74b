"""Parcels: liquid the grid can no longer hold flies on as Lagrangian parcels.

A stream of water 5-8 mm across is about a cell thick at the quick preset. The
free-surface method cannot hold liquid a cell thick: an interface cell with no fluid
neighbour has nothing to exchange mass with on most sides and empties, and the stream
breaks into cell-sized lumps (the reference solvers turn such cells into gas on purpose).
A real stream of that size stays whole for 0.2-0.6 s (Rayleigh-Plateau), longer than its
fall into the target. So the liquid leaves the grid there and keeps its mass and momentum
as a parcel (position, velocity, mass), as in Eulerian-to-Lagrangian spray models (Ling,
Zaleski & Scardovelli 2015).

Where parcels are born (the rules, both decided in the step's conversion kernel):

* **the stream rule**: in the open air (outside every container's cavity cylinder,
  :meth:`pourgen.sim.solver.FreeSurfaceLBM.add_container`; a pour also registers the
  table's spill layer; without containers there is no open air), an interface cell with
  liquid in it that does not rest on a wall (no solid among its five neighbours below)
  is marked ``IP`` after the stream-collide and emitted whole, filling or not. Where a
  cell turning fluid beside it stays (it rests on a wall, or lies in a container), the
  mark is taken back (:func:`pourgen.sim.kernels.surface_1`): that cell would face gas.
  The fluid behind an emitted cell becomes interface and goes the next step: liquid in
  flight leaves the grid a cell layer a step, within a few steps of leaving the lip. In
  the open air the liquid is a stream 1-2 cells across, which the grid does not
  resolve: kept there it breaks into cell-sized lumps, and a film held on the outside
  of a tipped cup drips off it in drops. Inside a container (a splash in the bowl, a
  film in the cup) and on a wall beneath it (a drop on the table, the liquid on top of
  the lip) the grid keeps its liquid. docs/pours.md has what each rule does
  (cup-bowl-f90-fast, quick, 4 s).
* **the stranded rule**: mass that a cell turning to gas must hand on, with no liquid
  neighbour to take it (before, it stayed in the gas cell, in mid-air, until liquid
  passed by), anywhere in the grid. That includes a deficit (an emptied cell's mass
  a little below zero, float32 rounding of the exchange): it flies as a parcel of
  negative mass, drawn as nothing, and is made good where it lands.

The cells that leave the grid in one step and lie within two cells of each other (linked
in the order of their cells) make one parcel: their summed mass and momentum (a cell's
fluid velocity; none for mass that was already stranded in a gas cell) at their mass
centre, so a stream sheds its whole cross-section a step as one parcel, not a mist of a
parcel per cell. Liquid that leaves where the last parcel born nearby (within two cells)
still is, goes into that parcel (mass, momentum and mass centre summed): a parcel grows
while it leaves the lip and the next one starts when it has moved on, so that each
carries the mean momentum of the liquid leaving over a few cells and steps. The liquid
converging on a lip from its sides would otherwise fly on as parcels that cross and
fan out as spray, where a real stream's colliding sides merge. A parcel has an id and
the id of the last parcel born within two cells of where it is born (the one before it
in its stream, or -1): the chain the surface joins into a tube
(:mod:`pourgen.sim.parcel_mesh`).

How they fly and where they merge back: under gravity and, while a parcel's thread to
the one before it is unbroken, that thread's pull (its tension and extensional
viscosity, :func:`pull_threads`: what holds a real stream together), in the exact step
of constant acceleration; no air drag, which changes a 5 mm drop's speed by under 1 %
over a 20 cm fall. The path is tested against the grid's flags along the way in
quarter-cell samples. A parcel gives its mass and momentum back to the first cell on its
path that holds liquid (fluid or interface) outside the stream (in a container, or
resting on a wall), or, when its path meets a wall (a container, the table, the domain's
edge), to the last open cell before the wall: a gas cell there becomes an interface cell
holding the parcel (a drop on the wall, which the stream-collide keeps in parcels mode;
on a wall beside it in the open air it flies on the next step). Mass is added to the
cell as it is (excess over a full cell is handed on by the next step's conversions);
the cell's velocity becomes the mass-weighted mean of its own and the parcel's.

Order: births are ranked by cell index (each cell emits at most once a step) and grouped,
and the groups take slots and ids, in that order; flight is per parcel; deposits run in slot order, one
after another (two parcels may land in one cell), and the survivors are compacted in
that order. So a CPU run is bit-identical run to run. A full parcel store refuses new
parcels, whose mass stays in its cell (nothing is lost), and counts them; the solver
turns that count into an error naming the setting.
"""

import math

import taichi as ti

from pourgen.sim import kernels as K
from pourgen.sim import lattice as L
from pourgen.sim import tiles as T
from pourgen.sim.parcel_mesh import BREAKUP_GROWTHS

#: containers whose cavity cylinders stop the stream rule (the pourer and the target)
MAX_CONTAINERS = 4
#: per container: body <- padded cell coordinates (3 x 3 matrix, then offset), cavity
#: radius, floor and rim height (body frame, metres), and 1 when in use
_CONTAINER_WORDS = 16
#: parcels test the grid along their path at this spacing (cells)
SAMPLE_CELLS = 0.25
#: at most this many samples a step (a parcel faster than 16 cells a step is a blow-up)
MAX_SAMPLES = 64
#: the predecessor of a new parcel is the last one born within this many cells
CHAIN_REACH = 2
#: ``dest`` of a parcel taking in liquid this step (its sums in pos, vel and weight)
ACCRETING = -3
#: a thread's stream: the parcels within this many cells of its younger end
BUNDLE_REACH = 2.0


class ParcelSet:
    """The parcel fields of one solver, placed by ``fb`` (a ``ti.FieldsBuilder``).

    Per parcel slot (``capacity`` of them): ``pos`` (3,) padded cell coordinates (cell
    (i, j, k) spans [i, i + 1) on each axis), ``vel`` (3,) cells a step, ``mass`` lattice
    mass (1 = a full cell at atmospheric density), ``pid`` its id, ``prev`` the id of the
    parcel before it in its stream (-1: none), ``born`` the step it was born in, and
    ``dest`` the padded linear cell it lands in this step (-1: still flying), ``growth``
    the e-foldings the Rayleigh-Plateau mode of the thread to ``prev`` has grown (it is
    broken from :data:`BREAKUP_GROWTHS` on), ``acc`` the thread's pull this step (cells
    a step^2), ``weight`` scratch for its birth. Slots hold ids in increasing order. The slots
    0 .. count[0] - 1 are in use. ``last``: (X, Y, Z) int32, the id of the last parcel
    born in each cell (-1: none). The births of a step are staged in ``e_*``."""

    def __init__(self, fb, shape: tuple, capacity: int) -> None:
        self.capacity = int(capacity)
        self.shape = tuple(shape)
        p = self.capacity
        self.pos = ti.Vector.field(3, ti.f32)
        self.vel = ti.Vector.field(3, ti.f32)
        self.mass = ti.field(ti.f32)
        self.pid, self.prev, self.born, self.dest = (ti.field(ti.i32) for _ in range(4))
        self.e_cell, self.e_order, self.e_slot = (ti.field(ti.i32) for _ in range(3))
        self.e_mass, self.weight = ti.field(ti.f32), ti.field(ti.f32)
        self.e_vel = ti.Vector.field(3, ti.f32)
        self.growth = ti.field(ti.f32)
        self.acc = ti.Vector.field(3, ti.f32)
        for f in (self.pos, self.vel, self.mass, self.pid, self.prev, self.born, self.dest,
                  self.e_cell, self.e_order, self.e_slot, self.e_mass, self.weight, self.e_vel,
                  self.growth, self.acc):
            fb.dense(ti.i, p).place(f)
        # counters: parcels in use, births staged, next id, births refused (store full),
        # parcels born in the last step
        self.counts = ti.field(ti.i32)
        fb.dense(ti.i, 5).place(self.counts)
        self.last = ti.field(ti.i32)
        fb.dense(ti.ijk, shape).place(self.last)
        self.cell_u = ti.Vector.field(3, ti.f32)  # a cell's parcel velocity (the stream rule)
        fb.dense(ti.ijk, shape).place(self.cell_u)
        self.containers = ti.field(ti.f32)
        fb.dense(ti.ij, (MAX_CONTAINERS, _CONTAINER_WORDS)).place(self.containers)

    #: indices into counts
    IN_USE, STAGED, NEXT_ID, REFUSED, BORN = 0, 1, 2, 3, 4


@ti.func
def inside_container(i, j, k, cont: ti.template()):
    """Does padded cell (i, j, k)'s centre lie in a container's cavity cylinder? (True
    everywhere when no container is registered: then there is no open air to speak of.)"""
    q = ti.Vector([i + 0.5, j + 0.5, k + 0.5])
    inside = cont[0, 15] < 0.5
    for c in ti.static(range(MAX_CONTAINERS)):
        if cont[c, 15] > 0.5:
            x = cont[c, 0] * q[0] + cont[c, 1] * q[1] + cont[c, 2] * q[2] + cont[c, 9]
            y = cont[c, 3] * q[0] + cont[c, 4] * q[1] + cont[c, 5] * q[2] + cont[c, 10]
            z = cont[c, 6] * q[0] + cont[c, 7] * q[1] + cont[c, 8] * q[2] + cont[c, 11]
            if x * x + y * y <= cont[c, 12] * cont[c, 12] and z >= cont[c, 13] and z <= cont[c, 14]:
                inside = True
    return inside


@ti.func
def rests_on_wall(i, j, k, n, flag: ti.template(), periodic: ti.template()):
    """Is there a wall among padded cell (i, j, k)'s five lattice neighbours below it?"""
    held = False
    for q in ti.static(range(1, 19)):
        if ti.static(K._C[q][2] == -1):
            a, b, c = K.nb(i, j, k, K._C[q][0], K._C[q][1], K._C[q][2], n, periodic)
            if (flag[a, b, c] & L.SOLID) != 0:
                held = True
    return held


@ti.func
def in_the_stream(i, j, k, n, flag: ti.template(), cont: ti.template(), periodic: ti.template()):
    """Is padded cell (i, j, k) where liquid leaves the grid (the stream rule): in the open
    air and not resting on a wall?"""
    return not inside_container(i, j, k, cont) and not rests_on_wall(i, j, k, n, flag, periodic)


@ti.func
def mark_stream_cell(i, j, k, n, flag: ti.template(), mass: ti.template(), phi: ti.template(),
                     f: ti.template(), g, ps: ti.template(), periodic: ti.template()):
    """The stream rule at one cell, after the stream-collide: an interface cell staying
    interface or turning fluid, with mass, not resting on a wall, in the open air, is
    marked IP (its neighbours read the same wall and liquid bits before and after the
    mark: the result does not depend on the order cells are visited). Its
    parcel's velocity is the fill-weighted mean of its own and its liquid neighbours' (in
    ``ps.cell_u``): a surface cell's own velocity scatters across a stream a cell or two
    thick."""
    fl = flag[i, j, k]
    if (fl == L.INTERFACE or fl == L.IF) and mass[i, j, k] > 0.0:
        if in_the_stream(i, j, k, n, flag, ps.containers, periodic):
            flag[i, j, k] = ti.u8(L.IP)
            w = phi[i, j, k]
            _, u = K.fluid_velocity(K.load19(f, i, j, k), g)
            mom = w * u
            for q in ti.static(range(1, 19)):
                a, b, c = K.nb(i, j, k, K._C[q][0], K._C[q][1], K._C[q][2], n, periodic)
                if flag[a, b, c] & (L.FLUID | L.INTERFACE):
                    wn = phi[a, b, c]
                    _, un = K.fluid_velocity(K.load19(f, a, b, c), g)
                    mom += wn * un
                    w += wn
            ps.cell_u[i, j, k] = mom / w


@ti.func
def stage_birth(ps: ti.template(), i, j, k, fl, m, f: ti.template(), g):
    """Stage a parcel of mass ``m`` from padded cell (i, j, k) (flag ``fl`` before it
    turned to gas; ``f`` the step's new distributions). Returns 1 when staged, 0 when the
    stage is full (the caller keeps the mass)."""
    taken = 0
    t = ti.atomic_add(ps.counts[ParcelSet.STAGED], 1)
    if t < ps.capacity:
        u = ti.Vector([0.0, 0.0, 0.0])
        if fl == L.IP:  # the stream rule: the neighbourhood's velocity
            u = ps.cell_u[i, j, k]
        elif fl & L.INTERFACE:  # a gas cell's distributions are stale: its mass lay still
            _, u = K.fluid_velocity(K.load19(f, i, j, k), g)
        ps.e_cell[t] = (i * ps.shape[1] + j) * ps.shape[2] + k
        ps.e_mass[t] = m
        ps.e_vel[t] = u
        taken = 1
    else:  # no room to stage it: the caller keeps the mass, and the refusal is counted
        ti.atomic_add(ps.counts[ParcelSet.STAGED], -1)
        ti.atomic_add(ps.counts[ParcelSet.REFUSED], 1)
    return taken


@ti.func
def _cell_of(lin, shape):
    return lin // (shape[1] * shape[2]), (lin // shape[2]) % shape[1], lin % shape[2]


@ti.func
def admit_births(ps: ti.template(), step_no, mass: ti.template(), mark: ti.template(),
                 size: ti.template(), periodic: ti.template()):
    """The staged births into parcels (top-level loops of the calling kernel): births
    within CHAIN_REACH cells of each other, linked in the order of their cells, are one
    parcel, with their summed mass and momentum at their mass centre (the stream's whole
    cross-section leaving the grid this step, not a parcel per cell)."""
    shape = ti.Vector([ps.shape[0], ps.shape[1], ps.shape[2]])
    n = shape - 2
    # rank by cell index (cells are unique within a step)
    for t in range(ps.counts[ParcelSet.STAGED]):
        r = 0
        for s in range(ps.counts[ParcelSet.STAGED]):
            if ps.e_cell[s] < ps.e_cell[t]:
                r += 1
        ps.e_order[r] = t
    for _ in range(1):  # one thread: the births in rank order
        staged = ps.counts[ParcelSet.STAGED]
        first_slot = ps.counts[ParcelSet.IN_USE]
        first_id = ps.counts[ParcelSet.NEXT_ID]
        made = 0
        for r in range(staged):
            t = ps.e_order[r]
            i, j, k = _cell_of(ps.e_cell[t], shape)
            slot = -2  # -2: no earlier birth in reach
            for r2 in range(r):
                if slot == -2:
                    s = ps.e_order[r2]
                    a, b, c = _cell_of(ps.e_cell[s], shape)
                    if ti.abs(a - i) <= CHAIN_REACH and ti.abs(b - j) <= CHAIN_REACH \
                            and ti.abs(c - k) <= CHAIN_REACH:
                        slot = ps.e_slot[s]
            prev = -1
            if slot == -2:  # the one last born near here
                for da, db, dc in ti.ndrange((-CHAIN_REACH, CHAIN_REACH + 1),
                                             (-CHAIN_REACH, CHAIN_REACH + 1),
                                             (-CHAIN_REACH, CHAIN_REACH + 1)):
                    a, b, c = i + da, j + db, k + dc
                    if a >= 0 and a < shape[0] and b >= 0 and b < shape[1] and c >= 0 and c < shape[2]:
                        if ps.last[a, b, c] < first_id:  # (this step's ids are not yet placed)
                            prev = ti.max(prev, ps.last[a, b, c])
                if prev >= 0 and ps.e_mass[t] > 0.0:
                    # still within reach of where it was born: it takes this liquid in
                    q = _slot_of(ps, prev, first_slot)
                    if q >= 0 and ps.mass[q] > 0.0:
                        here = ti.Vector([i + 0.5, j + 0.5, k + 0.5])
                        if ti.abs(ps.pos[q] - here).max() <= CHAIN_REACH:
                            slot = q
                            if ps.dest[q] != ACCRETING:  # its sums, to add to
                                ps.weight[q] = ps.mass[q]
                                ps.pos[q] = ps.mass[q] * ps.pos[q]
                                ps.vel[q] = ps.mass[q] * ps.vel[q]
                                ps.dest[q] = ACCRETING
            if slot == -2:  # a new parcel, after the one last born near here
                slot = first_slot + made
                if slot < ps.capacity:
                    ps.pos[slot] = ti.Vector([0.0, 0.0, 0.0])
                    ps.vel[slot] = ti.Vector([0.0, 0.0, 0.0])
                    ps.mass[slot] = 0.0
                    ps.weight[slot] = 0.0
                    ps.pid[slot] = first_id + made
                    ps.prev[slot] = prev
                    ps.born[slot] = step_no
                    ps.growth[slot] = 0.0
                    ps.dest[slot] = -1
                    made += 1
                else:
                    slot = -1
            ps.e_slot[t] = slot
            m = ps.e_mass[t]
            if slot >= 0:
                w = ti.abs(m) + 1e-12  # the mass centre (a deficit weighs as much as it lacks)
                ps.mass[slot] += m
                ps.vel[slot] += m * ps.e_vel[t]
                ps.pos[slot] += w * ti.Vector([i + 0.5, j + 0.5, k + 0.5])
                ps.weight[slot] += w
                ps.last[i, j, k] = ps.pid[slot]
            else:  # the store is full: the mass stays where it was, counted
                mass[i, j, k] = mass[i, j, k] + m
                T.mark_around(i, j, k, n, mark, size, periodic)
                ps.counts[ParcelSet.REFUSED] += 1
        ps.counts[ParcelSet.IN_USE] = first_slot + made
        ps.counts[ParcelSet.NEXT_ID] = first_id + made
        ps.counts[ParcelSet.STAGED] = 0
        ps.counts[ParcelSet.BORN] = made
    for slot in range(ps.counts[ParcelSet.IN_USE]):
        if slot >= ps.counts[ParcelSet.IN_USE] - ps.counts[ParcelSet.BORN] or ps.dest[slot] == ACCRETING:
            ps.pos[slot] = ps.pos[slot] / ps.weight[slot]
            m = ps.mass[slot]
            if m > 0.0:
                ps.vel[slot] = ps.vel[slot] / m
            else:
                ps.vel[slot] = ti.Vector([0.0, 0.0, 0.0])
            ps.dest[slot] = -1


@ti.func
def _slot_of(ps: ti.template(), pid, n):
    """The slot holding parcel id ``pid`` among slots 0 .. n - 1 (ids increase with the
    slot), or -1."""
    lo, hi = 0, n - 1
    found = -1
    while lo <= hi and found < 0:
        mid = (lo + hi) // 2
        v = ps.pid[mid]
        if v == pid:
            found = mid
        elif v < pid:
            lo = mid + 1
        else:
            hi = mid - 1
    return found


@ti.func
def pull_threads(ps: ti.template(), sigma, nu):
    """The threads between consecutive parcels of a stream, one step (a serial top-level
    loop): each unbroken thread grows its breakup mode and pulls its two ends together.

    A thread of radius r (continuity: the volume it carries over its length, as the
    surface draws it, :mod:`pourgen.sim.parcel_mesh`; or, where several chains fly side
    by side, the stream they make: the volume of the parcels within BUNDLE_REACH of its
    younger end over the bundle's length 2 BUNDLE_REACH) breaks up when its fastest
    Rayleigh-Plateau mode has grown BREAKUP_GROWTHS e-foldings, at the rate
    omega = sqrt(sigma / (rho r^3)) / (sqrt(8) + 6 Oh), Oh = mu / sqrt(rho sigma r)
    (Eggers & Villermaux 2008), summed step by step as the thread thins. Until then it
    carries the tension of a liquid thread, pi r sigma (its surface's 2 pi r sigma less
    the Laplace pressure sigma / r over its section), and resists stretching with
    Trouton's extensional viscosity, 3 mu pi r^2 (du/ds): what holds a real stream
    together while it falls, bends it straight and pulls a free end back. A thread
    shorter than its radius is a blob: no pull. Lattice units (density 1); without
    surface tension a thread never breaks and pulls with its viscosity only."""
    # the stream's volume about each parcel with a thread (its neighbours within
    # BUNDLE_REACH cells): a stream leaving a wide lip is several chains side by side
    for p in range(ps.counts[ParcelSet.IN_USE]):
        if ps.prev[p] >= 0 and ps.growth[p] < BREAKUP_GROWTHS and ps.mass[p] > 0.0:
            v = 0.0
            for q in range(ps.counts[ParcelSet.IN_USE]):
                if (ps.pos[q] - ps.pos[p]).norm_sqr() <= BUNDLE_REACH * BUNDLE_REACH:
                    v += ti.max(ps.mass[q], 0.0)
            ps.weight[p] = v
    for _ in range(1):
        n = ps.counts[ParcelSet.IN_USE]
        for p in range(n):
            ps.acc[p] = ti.Vector([0.0, 0.0, 0.0])
        for p in range(n):
            q = -1
            if ps.prev[p] >= 0 and ps.growth[p] < BREAKUP_GROWTHS and ps.mass[p] > 0.0:
                q = _slot_of(ps, ps.prev[p], n)
            if q >= 0 and ps.mass[q] > 0.0:
                d = ps.pos[q] - ps.pos[p]
                length = d.norm()
                volume = 0.5 * (ps.mass[p] + ps.mass[q])
                r = ti.sqrt(volume / (math.pi * ti.max(length, 1e-6)))
                # (within a bundle the stream's radius: its volume over the bundle's length)
                r = ti.max(r, ti.sqrt(ps.weight[p] / (math.pi * 2.0 * BUNDLE_REACH)))
                if sigma > 0.0:
                    oh = nu / ti.sqrt(sigma * r)
                    ps.growth[p] += ti.sqrt(sigma / (r * r * r)) / (2.8284271 + 6.0 * oh)
                if ps.growth[p] < BREAKUP_GROWTHS and length > r:
                    e = d / length
                    inv_m = 1.0 / ps.mass[p] + 1.0 / ps.mass[q]
                    du = (ps.vel[q] - ps.vel[p]).dot(e)  # > 0: the thread is being stretched
                    drag = 3.0 * nu * math.pi * r * r / length
                    # (explicit: at most half the stretching rate taken away in a step)
                    pull = math.pi * r * sigma + ti.min(drag, 0.5 / inv_m) * du
                    ps.acc[p] += (pull / ps.mass[p]) * e
                    ps.acc[q] -= (pull / ps.mass[q]) * e


@ti.func
def _wrap_cell(c, n, periodic: ti.template()):
    """Padded cell index of a sample (clamped into the padding, wrapped on periodic axes)."""
    out = ti.Vector([0, 0, 0])
    for a in ti.static(range(3)):
        v = c[a]
        if ti.static(periodic[a]):
            v = (v - 1) % n[a] + 1
        else:
            v = ti.min(ti.max(v, 0), n[a] + 1)
        out[a] = v
    return out


@ti.func
def fly(ps: ti.template(), flag: ti.template(), g, periodic: ti.template()):
    """One step of flight for every parcel (a top-level parallel loop): each sets ``dest``
    to the cell it lands in, or moves on."""
    shape = ti.Vector([flag.shape[0], flag.shape[1], flag.shape[2]])
    n = shape - 2
    for p in range(ps.counts[ParcelSet.IN_USE]):
        x = ps.pos[p]
        v = ps.vel[p]
        acc = ti.Vector([0.0, 0.0, -g]) + ps.acc[p]
        d = v + 0.5 * acc
        span = ti.max(ti.abs(d[0]), ti.max(ti.abs(d[1]), ti.abs(d[2])))
        samples = ti.min(ti.max(ti.cast(ti.ceil(span / SAMPLE_CELLS), ti.i32), 1), MAX_SAMPLES)
        here = _wrap_cell(ti.cast(ti.floor(x), ti.i32), n, periodic)
        dest = -1
        if flag[here[0], here[1], here[2]] & L.SOLID:
            # a wall moved over it: the first open neighbour, in a fixed order
            for q in ti.static(range(1, 19)):
                c = _wrap_cell(here + ti.Vector(K._C[q]), n, periodic)
                if dest < 0 and (flag[c[0], c[1], c[2]] & L.SOLID) == 0:
                    dest = (c[0] * shape[1] + c[1]) * shape[2] + c[2]
            if dest < 0:  # buried: wait where it is
                dest = -2
        else:
            last = here
            for s in range(1, samples + 1):
                c = _wrap_cell(ti.cast(ti.floor(x + d * (s / samples)), ti.i32), n, periodic)
                fc = flag[c[0], c[1], c[2]]
                if fc & L.SOLID:
                    # to the wall one axis at a time, so the cell it lands in is a
                    # lattice neighbour of the wall (or liquid met on the way)
                    at = last
                    stopped = False
                    for a in ti.static(range(3)):
                        if not stopped and at[a] != c[a]:
                            nxt = at
                            nxt[a] = c[a]
                            fn = flag[nxt[0], nxt[1], nxt[2]]
                            if fn & L.SOLID:
                                stopped = True
                            else:
                                at = nxt
                                stopped = (fn & (L.FLUID | L.INTERFACE)) != 0
                    dest = (at[0] * shape[1] + at[1]) * shape[2] + at[2]
                    break
                if (fc & (L.FLUID | L.INTERFACE)) != 0 and not in_the_stream(c[0], c[1], c[2], n, flag,
                                                                             ps.containers, periodic):
                    # (the stream's own cells leave the grid within a step or two: a parcel
                    # landing there would be sent off again, so it flies on with them)
                    dest = (c[0] * shape[1] + c[1]) * shape[2] + c[2]
                    break
                last = c
        if dest == -1:
            xn = x + d
            for a in ti.static(range(3)):
                if ti.static(periodic[a]):
                    xn[a] = (xn[a] - 1.0) % n[a] + 1.0
            ps.pos[p] = xn
            ps.vel[p] = v + acc
        elif dest == -2:
            ps.vel[p] = ti.Vector([0.0, 0.0, 0.0])
            dest = -1
        ps.dest[p] = dest


@ti.func
def _capped(u):
    uu = u.dot(u)
    out = u
    if uu > K.SPEED_LIMIT * K.SPEED_LIMIT:
        out = u * (K.SPEED_LIMIT / ti.sqrt(uu))
    return out


@ti.func
def deposit(ps: ti.template(), f: ti.template(), flag: ti.template(), bulk: ti.template(),
            mass: ti.template(), massex: ti.template(), phi: ti.template(), rho: ti.template(),
            mark: ti.template(), size: ti.template(), periodic: ti.template()):
    """The landed parcels' mass and momentum into their cells, in slot order, and the
    flying ones compacted to the front in the same order (a serial top-level loop)."""
    shape = ti.Vector([flag.shape[0], flag.shape[1], flag.shape[2]])
    n = shape - 2
    for _ in range(1):  # one thread: the parcels one after another
        w = 0
        for p in range(ps.counts[ParcelSet.IN_USE]):
            dest = ps.dest[p]
            if dest >= 0 and ps.mass[p] <= 0.0:
                # a deficit lands in liquid only; on a wall it waits for liquid to come
                i, j, k = _cell_of(dest, shape)
                if (flag[i, j, k] & (L.FLUID | L.INTERFACE)) == 0:
                    dest = -1
                    ps.vel[p] = ti.Vector([0.0, 0.0, 0.0])
            if dest >= 0:
                i, j, k = _cell_of(dest, shape)
                m_p = ps.mass[p]
                v_p = _capped(ps.vel[p])
                fl = flag[i, j, k]
                if fl & (L.FLUID | L.INTERFACE):
                    m_c = ti.max(mass[i, j, k], 0.0)
                    if m_p > 0.0:
                        fv = K.load19(f, i, j, k)
                        r_c, jm = K.moments(fv)
                        u_c = jm / r_c
                        u_n = _capped((m_c * u_c + m_p * v_p) / (m_c + m_p))
                        K.store19(f, i, j, k, fv + K.feq(r_c, u_n) - K.feq(r_c, u_c))
                    m = mass[i, j, k] + m_p
                    mass[i, j, k] = m
                    if fl == L.INTERFACE:
                        phi[i, j, k] = ti.min(ti.max(m / rho[i, j, k], 0.0), 1.0)
                else:  # an open gas cell before a wall: a drop on it
                    # as a liquid cell it takes in its neighbours' excess shares next step,
                    # which were counted for their other liquid neighbours: hold them back
                    owed = 0.0
                    for q in ti.static(range(1, 19)):
                        a, b, c = K.nb(i, j, k, K._C[q][0], K._C[q][1], K._C[q][2], n, periodic)
                        owed += massex[a, b, c]
                    m = mass[i, j, k] + m_p - owed
                    flag[i, j, k] = ti.u8(L.INTERFACE)
                    mass[i, j, k] = m
                    rho[i, j, k] = 1.0
                    phi[i, j, k] = ti.min(ti.max(m, 0.0), 1.0)
                    bulk[i, j, k] = ti.u8(0)
                    K.store19(f, i, j, k, K.feq(1.0, v_p))
                T.mark_around(i, j, k, n, mark, size, periodic)
            else:
                if w != p:
                    ps.pos[w] = ps.pos[p]
                    ps.vel[w] = ps.vel[p]
                    ps.mass[w] = ps.mass[p]
                    ps.pid[w] = ps.pid[p]
                    ps.prev[w] = ps.prev[p]
                    ps.born[w] = ps.born[p]
                    ps.growth[w] = ps.growth[p]
                ps.dest[w] = -1
                w += 1
        ps.counts[ParcelSet.IN_USE] = w


def container_words(pose_4x4, origin_m, dx_m: float, radius_m: float, z_lo_m: float,
                    z_hi_m: float):
    """The 16 words of a container at ``pose_4x4`` (body -> world): body = M q + b for a
    padded cell coordinate q (world = origin + (q - 1) dx), then radius, floor, rim, 1."""
    import numpy as np

    pose = np.asarray(pose_4x4, dtype=np.float64)
    rt = pose[:3, :3].T
    m = rt * dx_m
    b = rt @ (np.asarray(origin_m, dtype=np.float64) - dx_m - pose[:3, 3])
    return np.concatenate([m.reshape(-1), b, [radius_m, z_lo_m, z_hi_m, 1.0]]).astype(np.float32)
