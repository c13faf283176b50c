"""Compiled kernels (numba) behind the detectors' usual case.

Each kernel does, in one call, what :mod:`labkit.vision.spots` and
:mod:`labkit.vision.moments` describe as a chain of OpenCV and numpy steps, and gives
the same numbers: the numpy chain is the reference, kept for every case the kernels do
not cover, and the tests compare the two. The chain spends most of its time between the
steps (about a hundred small array operations for a 5×5 grid, each a microsecond or
more of Python and numpy overhead) and in OpenCV's general-purpose labelling; a full
detection must fit in a fraction of a millisecond to stay far below the vision period,
which the numpy chain cannot.

The heavy arithmetic (two products of the windows' pixels with the moment matrices)
stays with BLAS, called from the kernel as numpy's ``@`` calls it: the same float32
products as the reference's, through another BLAS build (scipy's, not numpy's), so the
numbers match to about 1e-6 px, not to the last bit.

The crowded spots' elliptical moments (:func:`ellipse_moments`, :func:`refine_crowded`)
have no numpy twin in the package: :mod:`labkit.vision.moments` calls the kernel, and
the tests hold it to a plain numpy version of the same formula, to about 1e-9 px.

The kernels are compiled on first use and cached on disk (``cache=True``, next to this
file), so the compile cost is paid once per installation, not in every process or
test run.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Use the kernels where they apply. False makes every detection take the numpy and
#: OpenCV reference path (the tests compare the two).
ENABLED = True

# What :func:`detect` and :func:`detect_grid` found (their first value), one name per
# outcome for the kernels and their callers.
NO_CONTRAST = 0  # the shrunk image's contrast is below the least a spot needs
NO_BLOBS = 1  # contrast, but no blob that could be a spot
UNUSUAL = 2  # windows of different sizes, no room, a crowded spot: measure the blobs one radius at a time
OTHER_RADIUS = 3  # the windows want the matrices of another outer radius: run again with those
MEASURED = 4  # every blob measured
NOT_THE_GRID = 5  # measured, but not the usual grid (a count, the ordering or a test): the reference decides
GRID = 6  # the grid, ordered and checked

# Every kernel uses error_model="numpy": a division by zero gives inf or NaN, as in
# numpy (an empty window's moments), not an exception.


@njit(cache=True, error_model="numpy")
def shrink(image, halvings):
    """:func:`labkit.vision.spots.shrink` for a factor ``f = 2**halvings``, bit for
    bit, with the darkest and brightest level of each of its rows (the labelling skips
    the rows that hold no blob pixel).

    For ``f >= 4`` each group of four pixels of a row comes from one 4-byte word, the
    pair sums of its bytes in two 16-bit lanes, so the compiler handles eight or
    sixteen words at a time; ``image``'s width is a multiple of ``f``.
    """
    f = 1 << halvings
    height, width = image.shape
    hs, ws = height // f, width // f
    count, first = shrink_rows(f)
    n = f * count
    if f == 1:
        small = image.copy()
    elif f == 2:
        small = np.empty((hs, ws), np.uint8)
        for i in range(hs):
            row, out = image[2 * i], small[i]
            for j in range(ws):
                out[j] = (np.uint16(row[2 * j]) + np.uint16(row[2 * j + 1]) + 1) >> 1
    else:
        small = np.empty((hs, ws), np.uint8)
        # (A copy only for an image cut out of a wider one.)
        words = np.ascontiguousarray(image).view(np.uint32)
        low = np.uint32(0x00FF00FF)
        eight, sixteen = np.uint32(8), np.uint32(16)
        groups = f // 4
        acc = np.empty(width // 4, np.uint32)
        # n = f · f/2 = 2**(2 halvings - 1).
        shift = np.uint32(2 * halvings - 1)
        half = np.uint32(n // 2)
        for i in range(hs):
            acc[:] = 0
            for r in range(first, first + count):
                w = words[i * f + r]
                for g in range(width // 4):
                    x = w[g]
                    a = (x & low) + ((x >> eight) & low)
                    acc[g] += (a & np.uint32(0xFFFF)) + (a >> sixteen)
            out = small[i]
            if groups == 1:
                for j in range(ws):
                    out[j] = np.uint8((acc[j] + half) >> shift)
            else:
                for j in range(ws):
                    t = np.uint32(0)
                    for g in range(groups):
                        t += acc[j * groups + g]
                    out[j] = np.uint8((t + half) >> shift)
    rows = small.shape[0]
    row_lo = np.empty(rows, np.uint8)
    row_hi = np.empty(rows, np.uint8)
    for y in range(rows):
        # Without a branch per pixel.
        lo, hi = np.uint8(255), np.uint8(0)
        for v in small[y]:
            lo = min(lo, v)
            hi = max(hi, v)
        row_lo[y], row_hi[y] = lo, hi
    return small, row_lo, row_hi


@njit(cache=True)
def shrink_rows(f):
    """How many rows of each block of ``f`` the shrink averages, and the first: the
    middle half, ``ceil(f / 2)`` rows."""
    count = (f + 1) // 2
    return count, (f - count) // 2


@njit(cache=True, error_model="numpy")
def rotation_costs(points, ref, stack):
    """Mean distance, px, between ``points[stack[r]]`` and the finite rows of ``ref``,
    for each rotation ``r`` of a grid (NaN when no row of ``ref`` is finite)."""
    rotations, n = stack.shape
    cost = np.zeros(rotations)
    known = 0
    for k in range(n):
        if not (np.isfinite(ref[k, 0]) and np.isfinite(ref[k, 1])):
            continue
        known += 1
        for r in range(rotations):
            du = points[stack[r, k], 0] - ref[k, 0]
            dv = points[stack[r, k], 1] - ref[k, 1]
            cost[r] += np.sqrt(du * du + dv * dv)
    if known == 0:
        cost[:] = np.nan
        return cost
    return cost / known


#: How many times the image's noise level a neighbourhood's darkest-to-brightest span
#: must exceed to count as contrast: Gaussian noise spans about 6.5 σ over the 576
#: pixels of nine 8-px blocks, and 10 σ leaves room for the shrunk image's tails.
NOISE_SPAN = 10.0


@njit(cache=True, error_model="numpy")
def noise_level(small):
    """The image's noise σ, grey levels: the median absolute difference of neighbouring
    pixels along every other row, over 0.954 (its value for Gaussian noise, √2 · 0.6745).
    A median: edges and texture, a minority of the pairs, barely move it."""
    height, width = small.shape
    counts = np.zeros(256, np.int64)
    total = 0
    for y in range(0, height, 2):
        row = small[y]
        for x in range(width - 1):
            counts[abs(np.int64(row[x + 1]) - np.int64(row[x]))] += 1
        total += max(width - 1, 0)
    if total == 0:
        return 0.0
    seen = 0
    for d in range(256):
        seen += counts[d]
        if 2 * seen >= total:
            return d / 0.954
    return 255 / 0.954


@njit(cache=True, error_model="numpy")
def cuts(small, lo, hi, tile, min_contrast, dark):
    """The threshold of each tile of the shrunk image, as whole grey levels.

    ``tile == 0``: one threshold for the whole image, half-way between its darkest and
    brightest levels ``lo`` and ``hi``. Otherwise a threshold per ``tile × tile`` block
    that follows the local background: half-way between the darkest and brightest
    levels of the block and its eight neighbours, where those differ by at least
    ``min_contrast`` (or, in a noisy image, :data:`NOISE_SPAN` times its noise level,
    :func:`noise_level`, at most half the image's contrast); a block with less (plain paper, the inside of a spot larger than
    the neighbourhood) takes the mean of its neighbours' thresholds, spread from the
    blocks that have one; with none at all, nothing is a blob (-1 for ``dark`` spots:
    every level is above it; 255 for bright ones).

    Returns
    -------
    cut : (rows, cols) int16
        Blob pixels are those at or below ``cut`` (dark spots) or above it (bright),
        as ``cv2.threshold`` compares a uint8 image with ``floor`` of its threshold.
    tile : int
        The blocks' side, shrunk px (the image's larger side for one threshold).
    level : float
        The threshold, or the mean of the blocks' that have their own (NaN when none
        has).
    """
    height, width = small.shape
    if tile == 0:
        cut = np.empty((1, 1), np.int16)
        level = (float(lo) + float(hi)) / 2
        cut[0, 0] = int(np.floor(level))
        return cut, max(height, width, 1), level
    th, tw = (height + tile - 1) // tile, (width + tile - 1) // tile
    # Each block's darkest and brightest levels: the columns' extremes over the block's
    # rows (a pass the compiler vectorises), then over the block's columns.
    cmin = np.empty(width, np.uint8)
    cmax = np.empty(width, np.uint8)
    bmin = np.empty((th, tw), np.int64)
    bmax = np.empty((th, tw), np.int64)
    for by in range(th):
        cmin[:] = 255
        cmax[:] = 0
        for y in range(by * tile, min(by * tile + tile, height)):
            row = small[y]
            for x in range(width):
                cmin[x] = min(cmin[x], row[x])
                cmax[x] = max(cmax[x], row[x])
        for bx in range(tw):
            a, b = np.uint8(255), np.uint8(0)
            for x in range(bx * tile, min(bx * tile + tile, width)):
                a = min(a, cmin[x])
                b = max(b, cmax[x])
            bmin[by, bx], bmax[by, bx] = a, b
    floor = max(float(min_contrast), min(NOISE_SPAN * noise_level(small), (float(hi) - float(lo)) / 2))
    # Over each block's neighbourhood: along the rows of blocks, then the columns.
    rmin, rmax = bmin.copy(), bmax.copy()
    for by in range(th):
        for bx in range(tw):
            for xx in range(max(bx - 1, 0), min(bx + 2, tw)):
                rmin[by, bx] = min(rmin[by, bx], bmin[by, xx])
                rmax[by, bx] = max(rmax[by, bx], bmax[by, xx])
    level = np.full((th, tw), np.nan)
    known = np.zeros((th, tw), np.bool_)
    total, count = 0.0, 0
    for by in range(th):
        for bx in range(tw):
            a, b = rmin[by, bx], rmax[by, bx]
            for yy in range(max(by - 1, 0), min(by + 2, th)):
                a = min(a, rmin[yy, bx])
                b = max(b, rmax[yy, bx])
            if b - a >= floor:
                level[by, bx] = (a + b) / 2
                known[by, bx] = True
                total += level[by, bx]
                count += 1
    mean = total / count if count else np.nan
    # Spread the thresholds into the blocks with none, ring after ring of blocks (a
    # breadth-first walk): each takes the mean of its neighbours of the ring before.
    if count == th * tw:
        return level.astype(np.int16), tile, mean
    ring = np.full((th, tw), -1, np.int64)
    queue = np.empty(th * tw, np.int64)
    end = 0
    for by in range(th):
        for bx in range(tw):
            if known[by, bx]:
                ring[by, bx] = 0
                queue[end] = by * tw + bx
                end += 1
    head = 0
    while head < end:
        by, bx = queue[head] // tw, queue[head] % tw
        head += 1
        for yy in range(max(by - 1, 0), min(by + 2, th)):
            for xx in range(max(bx - 1, 0), min(bx + 2, tw)):
                if ring[yy, xx] < 0:
                    ring[yy, xx] = ring[by, bx] + 1
                    queue[end] = yy * tw + xx
                    end += 1
    for q in range(end):
        by, bx = queue[q] // tw, queue[q] % tw
        if ring[by, bx] == 0:
            continue
        total, count = 0.0, 0
        for yy in range(max(by - 1, 0), min(by + 2, th)):
            for xx in range(max(bx - 1, 0), min(bx + 2, tw)):
                if ring[yy, xx] == ring[by, bx] - 1:
                    total += level[yy, xx]
                    count += 1
        level[by, bx] = total / count
    known = ring >= 0
    cut = np.full((th, tw), -1 if dark else 255, np.int16)
    for by in range(th):
        for bx in range(tw):
            if known[by, bx]:
                cut[by, bx] = int(np.floor(level[by, bx]))
    return cut, tile, mean


@njit(cache=True, error_model="numpy")
def label_blobs(small, cut, tile, dark, row_lo, row_hi):
    """``cv2.threshold`` then ``cv2.connectedComponentsWithStats`` (8-connected),
    without the background: per blob ``(x, y, w, h, area)`` and the centroid of its
    pixels, in the order of each blob's first pixel in raster order. ``row_lo`` and
    ``row_hi`` are each row's darkest and brightest levels (:func:`shrink`).

    Blob pixels are those at or below their block's ``cut`` (dark) or above it
    (bright), blocks of ``tile × tile`` pixels (:func:`cuts`), as ``cv2.threshold``
    with ``THRESH_BINARY_INV`` / ``THRESH_BINARY`` selects them for a uint8 image and
    one threshold. Runs of blob pixels along rows are joined into blobs with a
    union-find on the runs; a grid's frame holds a few hundred runs, not tens of
    thousands of pixels to label.
    """
    height, width = small.shape
    # Each pixel's cut along the current row of blocks, and the row's extremes.
    cx = np.empty(width, np.int16)
    c_lo, c_hi = 0, 0
    cap = height * ((width + 1) // 2)
    rrow = np.empty(cap, np.int32)
    rx0 = np.empty(cap, np.int32)
    rx1 = np.empty(cap, np.int32)
    parent = np.empty(cap, np.int32)
    n = 0
    prev_start, prev_end = 0, 0
    fg = np.zeros(width + 2, np.uint8)
    trans = np.empty(width + 1, np.int32)
    for y in range(height):
        if y % tile == 0:
            c_lo, c_hi = 1 << 20, -(1 << 20)
            for bx in range(cut.shape[1]):
                c = cut[y // tile, bx]
                cx[bx * tile: min(bx * tile + tile, width)] = c
                c_lo = min(c_lo, c)
                c_hi = max(c_hi, c)
        if (row_lo[y] > c_hi) if dark else (row_hi[y] <= c_lo):
            # Most rows hold no blob: not even a pass over their pixels.
            prev_start, prev_end = n, n
            continue
        row = small[y]
        start = n
        # Where runs of blob pixels start and end along the row, without a branch per
        # pixel (the image's pattern defeats branch prediction, which costs more than
        # the arithmetic): the blob mask, then every position stored and the count
        # advanced only where the mask changes.
        # The row's first and last blob pixels, also without a branch.
        first, last = width, -1
        if dark:
            for x in range(width):
                f = np.int64(np.int16(row[x]) <= cx[x])
                fg[x + 1] = f
                first = min(first, x + (1 - f) * width)
                last = max(last, f * x - (1 - f))
        else:
            for x in range(width):
                f = np.int64(np.int16(row[x]) > cx[x])
                fg[x + 1] = f
                first = min(first, x + (1 - f) * width)
                last = max(last, f * x - (1 - f))
        # Runs start and end (one past) between them.
        k = 0
        for x in range(first, last + 2):
            trans[k] = x
            k += fg[x + 1] != fg[x]
        for r in range(0, k, 2):
            x0, x = trans[r], trans[r + 1]
            rrow[n], rx0[n], rx1[n], parent[n] = y, x0, x - 1, n
            # 8-connected to every run of the row above that overlaps [x0-1, x].
            for p in range(prev_start, prev_end):
                if rx0[p] <= x and rx1[p] >= x0 - 1:
                    a = p
                    while parent[a] != a:
                        a = parent[a]
                    b = n
                    while parent[b] != b:
                        b = parent[b]
                    # The smaller index stays the root: the blob's first run.
                    if a < b:
                        parent[b] = a
                    elif b < a:
                        parent[a] = b
            n += 1
        prev_start, prev_end = start, n
    label = np.empty(n, np.int32)
    count = 0
    for r in range(n):
        a = r
        while parent[a] != a:
            a = parent[a]
        if a == r:
            label[r] = count
            count += 1
        else:
            label[r] = label[a]
    stats = np.zeros((count, 5), np.int32)
    lo = np.full((count, 2), 1 << 30, np.int64)
    hi = np.full((count, 2), -1, np.int64)
    sums = np.zeros((count, 2), np.float64)
    for r in range(n):
        k = label[r]
        length = rx1[r] - rx0[r] + 1
        lo[k, 0] = min(lo[k, 0], rx0[r])
        hi[k, 0] = max(hi[k, 0], rx1[r])
        lo[k, 1] = min(lo[k, 1], rrow[r])
        hi[k, 1] = max(hi[k, 1], rrow[r])
        stats[k, 4] += length
        sums[k, 0] += (rx0[r] + rx1[r]) * length / 2
        sums[k, 1] += rrow[r] * length
    centres = np.empty((count, 2), np.float64)
    for k in range(count):
        stats[k, 0] = lo[k, 0]
        stats[k, 1] = lo[k, 1]
        stats[k, 2] = hi[k, 0] - lo[k, 0] + 1
        stats[k, 3] = hi[k, 1] - lo[k, 1] + 1
        centres[k, 0] = sums[k, 0] / stats[k, 4]
        centres[k, 1] = sums[k, 1] / stats[k, 4]
    return stats, centres, (rrow[:n].copy(), rx0[:n].copy(), rx1[:n].copy(), label)


@njit(cache=True, error_model="numpy")
def runs_of(labels):
    """The runs of a label image (0 background): each run's row, first and last column
    and blob (``label - 1``, the index of ``cv2.connectedComponentsWithStats``'s stats
    without the background), as :func:`label_blobs` gives them."""
    height, width = labels.shape
    n = 0
    for y in range(height):
        for x in range(width):
            if labels[y, x] != 0 and (x == 0 or labels[y, x - 1] != labels[y, x]):
                n += 1
    rrow = np.empty(n, np.int32)
    rx0 = np.empty(n, np.int32)
    rx1 = np.empty(n, np.int32)
    rlabel = np.empty(n, np.int32)
    k = -1
    for y in range(height):
        for x in range(width):
            b = labels[y, x]
            if b == 0:
                continue
            if x == 0 or labels[y, x - 1] != b:
                k += 1
                rrow[k], rx0[k], rlabel[k] = y, x, b - 1
            rx1[k] = x
    return rrow, rx0, rx1, rlabel


@njit(cache=True, error_model="numpy")
def room(centre, extent, own, runs, f):
    """Distance, px, from each spot's centre to the nearest other blob's edge, less a
    pixel and a half for that edge's blur (1e6 when there is none).

    Two measures of a neighbour's edge, the nearer one counting. A neighbour about the
    spot's size (at most twice its extent) is a disc of its coarse extent around its
    centre: that covers its blur on every side, as a tilted grid's spots need. Any blob
    at all, of any size, is its pixels: ``runs`` of the shrunk image (:func:`label_blobs`,
    :func:`runs_of`), each covering full-resolution pixels ``f·x0 .. f·(x1 + 1) - 1`` of
    rows ``f·y .. f·y + f - 1``, so that a long blob nearby (a cable, a sheet's edge, a
    shadow) leaves a spot the room its pixels leave, not that of a disc as wide as the
    blob is long. ``own`` is each spot's blob.
    """
    rrow, rx0, rx1, rlabel = runs
    n = centre.shape[0]
    out = np.full(n, 1e6)
    for j in range(n):
        d2 = np.inf
        for r in range(rrow.size):
            if rlabel[r] != own[j]:
                du = max(rx0[r] * f - centre[j, 0], 0.0, centre[j, 0] - ((rx1[r] + 1) * f - 1))
                dv = max(rrow[r] * f - centre[j, 1], 0.0, centre[j, 1] - (rrow[r] * f + f - 1))
                d2 = min(d2, du * du + dv * dv)
        dmin = np.sqrt(d2)
        for q in range(n):
            if q != j and extent[q] <= 2 * extent[j]:
                d = np.sqrt((centre[j, 0] - centre[q, 0]) ** 2 + (centre[j, 1] - centre[q, 1]) ** 2) - extent[q]
                dmin = min(dmin, d)
        if dmin < np.inf:
            out[j] = np.floor(dmin - 1.5)
    return out


@njit(cache=True, error_model="numpy")
def windows(stats, blob_centres, runs, f, width, height, min_area, max_area, margin, ring):
    """From the shrunk image's blobs to the windows that measure them, as
    :func:`labkit.vision.spots.detect_spots` and :func:`labkit.vision.blobs.measure` choose them.

    Returns
    -------
    at_border : int
        Blobs left out for touching the shrunk image's border.
    ic : (n, 2) intp
        Window centres (full resolution) of the blobs kept.
    outer : (n,) intp
        Each window's outer disc radius (< 2: no room).
    blobs : (n, 5) float64
        Per blob: its coarse centre ``u, v`` (full resolution), semi-extent, px, the
        room its neighbours leave it (:func:`room`), px, and its area in shrunk pixels.
    """
    nb = stats.shape[0]
    sh, sw = height // f, width // f
    keep = np.zeros(nb, np.bool_)
    at_border = 0
    for b in range(nb):
        x, y, w, h, area = stats[b, 0], stats[b, 1], stats[b, 2], stats[b, 3], stats[b, 4]
        # Area in range, and the fill ratio of the bounding box (π/4 for an ellipse;
        # lines and rings fill less).
        k = area * (f * f) >= 0.25 * min_area and area * (f * f) <= max_area and area >= 0.3 * w * h
        touching = x == 0 or y == 0 or x + w == sw or y + h == sh
        if k and touching:
            at_border += 1
        keep[b] = k and not touching
    idx = np.flatnonzero(keep)
    n = idx.size
    centre = np.empty((n, 2))
    extent = np.empty(n)
    for j in range(n):
        b = idx[j]
        # A shrunk pixel i covers full-resolution pixels f·i .. f·i + f - 1.
        centre[j, 0] = blob_centres[b, 0] * f + (f - 1) / 2
        centre[j, 1] = blob_centres[b, 1] * f + (f - 1) / 2
        extent[j] = max(stats[b, 2], stats[b, 3]) * (f / 2)
    rooms = room(centre, extent, idx.astype(np.int32), runs, f)
    ic, outer = outer_radii(centre, extent, rooms, f, margin, ring, width, height)
    blobs = np.empty((n, 5))
    for j in range(n):
        blobs[j, 0], blobs[j, 1] = centre[j, 0], centre[j, 1]
        blobs[j, 2], blobs[j, 3], blobs[j, 4] = extent[j], rooms[j], stats[idx[j], 4]
    return at_border, ic, outer, blobs


@njit(cache=True, error_model="numpy")
def outer_radii(centre, extent, rooms, f, margin, ring, width, height):
    """Each blob's window centre (its coarse centre, rounded) and the outer radius of
    its disc (< 2: no room): one radius for all, the largest any blob needs (its coarse
    extent, a shrunk pixel's error and the blur margin), so that a grid's spots share one
    read of the image; smaller only for a blob whose neighbour (``rooms``,
    :func:`room`) or the image's border is nearer, less the background ring."""
    n = centre.shape[0]
    ic = np.empty((n, 2), np.intp)
    outer = np.empty(n, np.intp)
    if n == 0:
        return ic, outer
    want = int(np.ceil(extent.max() + f + margin))
    for j in range(n):
        ic[j, 0], ic[j, 1] = int(np.rint(centre[j, 0])), int(np.rint(centre[j, 1]))
        border = min(min(ic[j, 0], width - 1 - ic[j, 0]), min(ic[j, 1], height - 1 - ic[j, 1]))
        outer[j] = int(min(float(want), min(rooms[j], float(border)) - ring))
    return ic, outer


@njit(cache=True, error_model="numpy")
def find_windows(trimmed, halvings, dark, width, height, min_contrast, tile, min_area, max_area, margin, ring):
    """:func:`shrink`, :func:`cuts` (blocks of ``tile`` shrunk px, 0 for one threshold),
    :func:`label_blobs` and :func:`windows` in one call.

    Returns ``(lo, hi, level, at_border, ic, outer, blobs)``, ``level`` the threshold
    (:func:`cuts`); no blobs (empty ``ic``) when the shrunk image's contrast ``hi - lo``
    is below ``min_contrast``.
    """
    small, row_lo, row_hi = shrink(trimmed, halvings)
    lo, hi = row_lo.min(), row_hi.max()
    if hi - lo < min_contrast:
        return lo, hi, np.nan, 0, np.empty((0, 2), np.intp), np.empty(0, np.intp), np.empty((0, 5))
    cut, side, level = cuts(small, lo, hi, tile, min_contrast, dark)
    stats, centres, runs = label_blobs(small, cut, side, dark, row_lo, row_hi)
    at_border, ic, outer, blobs = windows(stats, centres, runs, 1 << halvings, width, height, min_area,
                                          max_area, margin, ring)
    return lo, hi, level, at_border, ic, outer, blobs


@njit(cache=True, error_model="numpy")
def gather(image, ic, half, dtype=np.uint8, step=1):
    """:func:`labkit.vision.moments.gather` (windows of half-size ``half``, every
    ``step``-th pixel), twice as fast: flat unsigned indices, which need no wrap-around
    test per pixel; the pixels as ``dtype`` (float32 for the products, without a second
    pass to convert them)."""
    k = half - half % step
    side = 2 * k // step + 1
    n = ic.shape[0]
    out = np.empty((n, side * side), dtype)
    flat = image.ravel()
    width = image.shape[1]
    for i in range(n):
        base = (ic[i, 1] - k) * width + ic[i, 0] - k
        o = out[i]
        for r in range(side):
            src = base + r * step * width
            dst = r * side
            for q in range(side):
                o[np.uintp(dst + q)] = flat[np.uintp(src + q * step)]
    return out


@njit(cache=True, error_model="numpy")
def measure_windows(image, ic, half, blocks, first, step, r_first, margin, dark, plateau, min_area, max_area,
                    min_roundness):
    """:func:`labkit.vision.blobs.measure` for blobs
    that all share one outer radius, with the same arithmetic: :func:`window_sums`,
    :func:`sums_moments` and :func:`spot_props`.

    Returns
    -------
    centroids : (n, 2) float64
    props : (7, n) float64
        As :func:`spot_props`; for crowded spots the values are those of the round
        disc, to be refined.
    """
    S, centres, semi, crowded = window_sums(image, ic, half, blocks, first, step, r_first, margin, dark, plateau)
    cen, mass, cov = sums_moments(S, centres)
    return cen, spot_props(mass, cov, semi, crowded, min_area, max_area, min_roundness)


@njit(cache=True, error_model="numpy")
def plateau_levels(background, contrast, plateau, dark):
    """The plateau of :func:`labkit.vision.moments.plateau_level`: ``plateau`` times
    the contrast beyond the background, in whole grey levels 0 to 255 (no usable
    contrast: 0 for dark spots, 255 for bright, which clips nothing)."""
    n = background.size
    out = np.empty(n, np.uint8)
    for i in range(n):
        b, c = np.float64(background[i]), np.float64(contrast[i])
        level = b - plateau * c if dark else b + plateau * c
        if not np.isfinite(level):
            level = 0.0 if dark else 255.0
        out[i] = np.uint8(np.rint(min(max(level, 0.0), 255.0)))
    return out


@njit(cache=True, error_model="numpy")
def first_look(S1, margin, r_first, outer, plateau, dark):
    """From the first look's sums (:func:`labkit.vision.moments.moment_matrix`'s
    columns, over each blob's whole window) to the disc each spot is measured over.

    The disc is centred on the first look's centroid, rounded to a pixel (``shift``
    from the window's centre), and is the smallest that holds the spot and its blur
    margin there: ``ceil(semi + margin + rounding offset)``, at least ``r_first``. It
    must fit inside the window, whose room the neighbours and the image border set:
    when it does not (``short``) the spot is *crowded* and keeps the window's centre and
    its largest disc, ``outer``. A window with no usable first look (NaN: an empty
    window) also keeps both, not crowded.

    Returns
    -------
    shift : (n, 2) intp
    radius : (n,) intp
    short : (n,) bool
    semi : (n,) float64
        The first look's semi-major axis, px.
    level : (n,) float32
        The plateau the second look clips to (:func:`plateau_levels`).
    """
    n = S1.shape[0]
    shift = np.zeros((n, 2), np.intp)
    radius = np.full(n, outer, np.intp)
    short = np.zeros(n, np.bool_)
    semi = np.empty(n)
    contrast = np.empty(n)
    for i in range(n):
        m0 = np.float64(S1[i, 0])
        du, dv = S1[i, 1] / m0, S1[i, 2] / m0
        uu = S1[i, 3] / m0 - du * du
        vv = S1[i, 4] / m0 - dv * dv
        uv = S1[i, 5] / m0 - du * dv
        hd = np.sqrt(((uu - vv) / 2) ** 2 + uv * uv)
        a = 2 * np.sqrt(max((uu + vv) / 2 + hd, 0.0))
        contrast[i] = m0 / (4 * np.pi * np.sqrt(max(uu * vv - uv * uv, 0.0)))
        semi[i] = a
        if np.isfinite(du) and np.isfinite(dv) and np.isfinite(a):
            su, sv = np.rint(du), np.rint(dv)
            r = max(np.ceil(a + margin + max(abs(du - su), abs(dv - sv))), r_first)
            if r + max(abs(su), abs(sv)) <= outer:
                radius[i] = int(r)
                shift[i, 0], shift[i, 1] = int(su), int(sv)
            else:
                short[i] = True
    level = plateau_levels(S1[:, 6].copy(), contrast, plateau, dark).astype(np.float32)
    return shift, radius, short, semi, level


@njit(cache=True, error_model="numpy")
def window_sums(image, ic, half, blocks, first, step, r_first, margin, dark, plateau):
    """The numpy sums of :func:`labkit.vision.blobs.measure` for blobs that all share one outer radius:
    the first look over each whole window, then the nine sums over the disc that holds
    the spot around where the first look found it.

    Parameters
    ----------
    image : (height, width) uint8, C-contiguous
        The image; every window lies inside it.
    ic : (n, 2) intp
        Window centres.
    half : int
        The windows' half-size, ``outer + RING``.
    blocks : (len(radii), P, 9) float32
        :func:`labkit.vision.moments.moment_matrix` for each of the radii
        ``r_first .. r_first + len - 1`` (the last the outer one, P its pixels), each
        in the first ``(2 (r + RING) + 1)²`` rows of its block, on its own square.
    first, step
        The first look's ``moment_matrix(outer, dark, step)``, and ``step``.

    Returns
    -------
    S : (n, 9) float64
        The sums (:func:`labkit.vision.moments.moment_matrix`'s columns).
    centres : (n, 2) intp
        The centre of each spot's disc.
    semi : (n,) float64
        The first look's semi-major axis.
    crowded : (n,) bool
        Whether the disc that holds the spot does not fit in its window (then it keeps
        the window's centre and its outer disc).
    """
    n = ic.shape[0]
    nr = blocks.shape[0]
    R = r_first + nr - 1
    # Both products are BLAS's sgemm, as numpy's ``@`` is.
    S1 = np.dot(gather(image, ic, half, np.float32, step), first)
    shift, radius, crowded, semi, lv = first_look(S1, margin, r_first, R, plateau, dark)
    # Each spot's own window: around the first look's centroid, rounded.
    ic2 = ic + shift
    pick = radius - r_first
    # The second product over only the square of the disc each spot was given (its
    # own moment matrix, not the outer window's zero-padded one): the pixels beyond it
    # carry no weight. Clipped as they are read.
    S = np.empty((n, 9))
    flat = image.ravel()
    width = image.shape[1]
    for k in np.unique(pick):
        sel = np.flatnonzero(pick == k)
        hk = half - (nr - 1 - k)
        sk = 2 * hk + 1
        W2 = np.empty((sel.size, sk * sk), np.float32)
        for j in range(sel.size):
            i = sel[j]
            base = (ic2[i, 1] - hk) * width + ic2[i, 0] - hk
            out = W2[j]
            c = lv[i]
            for a in range(sk):
                src = base + a * width
                dst = a * sk
                # (Unsigned indices: no wrap-around test per pixel.)
                if dark:
                    for b in range(sk):
                        out[np.uintp(dst + b)] = max(np.float32(flat[np.uintp(src + b)]), c)
                else:
                    for b in range(sk):
                        out[np.uintp(dst + b)] = min(np.float32(flat[np.uintp(src + b)]), c)
        S[sel] = np.dot(W2, blocks[k, :sk * sk])
    return S, ic2, semi, crowded


@njit(cache=True, error_model="numpy")
def sums_moments(S, centres):
    """:func:`labkit.vision.moments.moments_from_sums`: the centroid (of the deficit
    divided by the plane, to first order in its slope), the mass and the central second
    moments (of the plain deficit) of each window's nine sums, about its ``centres``."""
    n = S.shape[0]
    cen = np.empty((n, 2))
    mass = np.empty(n)
    cov = np.empty((n, 3))
    for i in range(n):
        g0, g1 = S[i, 7] / S[i, 6], S[i, 8] / S[i, 6]
        m0 = S[i, 0] - g0 * S[i, 1] - g1 * S[i, 2]
        mx = S[i, 1] - g0 * S[i, 3] - g1 * S[i, 5]
        my = S[i, 2] - g0 * S[i, 5] - g1 * S[i, 4]
        cen[i, 0] = mx / m0 + centres[i, 0]
        cen[i, 1] = my / m0 + centres[i, 1]
        mu, mv = S[i, 1] / S[i, 0], S[i, 2] / S[i, 0]
        mass[i] = S[i, 0]
        cov[i, 0] = S[i, 3] / S[i, 0] - mu * mu
        cov[i, 1] = S[i, 4] / S[i, 0] - mv * mv
        cov[i, 2] = S[i, 5] / S[i, 0] - mu * mv
    return cen, mass, cov


@njit(cache=True, error_model="numpy")
def spot_shape(cov):
    """:func:`labkit.vision.moments.spot_shape`: per spot ``(trace, (uu - vv) / 2 /
    trace, uv / trace)`` of its second moments ``cov`` (n, 3)."""
    n = cov.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        trace = cov[i, 0] + cov[i, 1]
        out[i, 0], out[i, 1], out[i, 2] = trace, (cov[i, 0] - cov[i, 1]) / 2 / trace, cov[i, 2] / trace
    return out


@njit(cache=True, error_model="numpy")
def axes_angles(cov):
    """:func:`axes_angle` of each spot's second moments ``cov`` (n, 3): an (n, 3) array
    of the two eigenvalues and the angle."""
    n = cov.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        out[i, 0], out[i, 1], out[i, 2] = axes_angle(cov[i, 0], cov[i, 1], cov[i, 2])
    return out


@njit(cache=True, error_model="numpy")
def spot_props(mass, cov, semi, crowded, min_area, max_area, min_roundness):
    """A spot's size, shape and depth from its mass and second moments, and the final
    tests of :func:`labkit.vision.detect_spots`.

    Returns
    -------
    props : (7, n) float64
        Rows ``semi, area, roundness, contrast, angle, crowded, good`` as
        :class:`labkit.vision.spots.Spots` holds them: ``semi`` twice the root of the
        larger eigenvalue (kept as given for a crowded spot, whose ellipse fit sized
        it), ``area`` the ellipse's of the same moments, ``crowded`` and ``good`` as 0
        or 1 (``good``: a positive mass, the area in range and roundness enough).
    """
    n = mass.shape[0]
    # Two arrays rather than ten: each array handed back to Python costs about a
    # microsecond, more than the arithmetic here for a grid's spots.
    props = np.empty((7, n))
    for i in range(n):
        l0, l1, angle = axes_angle(cov[i, 0], cov[i, 1], cov[i, 2])
        l0, l1 = max(l0, 0.0), max(l1, 0.0)
        area = 4 * np.pi * np.sqrt(l0 * l1)
        roundness = np.sqrt(l1 / l0)
        props[0, i] = semi[i] if crowded[i] else 2 * np.sqrt(l0)
        props[1, i] = area
        props[2, i] = roundness
        props[3, i] = mass[i] / area
        props[4, i] = angle
        props[5, i] = crowded[i]
        props[6, i] = mass[i] > 0 and area >= min_area and area <= max_area and roundness >= min_roundness
    return props


@njit(cache=True, error_model="numpy")
def _cross(pts, a, b, c):
    return (pts[b, 0] - pts[a, 0]) * (pts[c, 1] - pts[a, 1]) - (pts[b, 1] - pts[a, 1]) * (pts[c, 0] - pts[a, 0])


@njit(cache=True, error_model="numpy")
def _hull(pts):
    """Indices of the convex hull's vertices (Andrew's monotone chain), collinear
    points left out, counter-clockwise with ``v`` up: clockwise on the screen."""
    n = pts.shape[0]
    # Sort by (u, v): by u, then insertion sort among equal u (few points).
    order = np.argsort(pts[:, 0], kind="mergesort")
    for i in range(1, n):
        j = i
        while j > 0 and pts[order[j - 1], 0] == pts[order[j], 0] and pts[order[j - 1], 1] > pts[order[j], 1]:
            order[j - 1], order[j] = order[j], order[j - 1]
            j -= 1
    hull = np.empty(2 * n, np.intp)
    k = 0
    for t in range(n):
        while k >= 2 and _cross(pts, hull[k - 2], hull[k - 1], order[t]) <= 0:
            k -= 1
        hull[k] = order[t]
        k += 1
    lower = k + 1
    for t in range(n - 2, -1, -1):
        while k >= lower and _cross(pts, hull[k - 2], hull[k - 1], order[t]) <= 0:
            k -= 1
        hull[k] = order[t]
        k += 1
    # The last vertex is the first again.
    return hull[:k - 1]


@njit(cache=True, error_model="numpy")
def four_point_homography(src, dst):
    """The homography taking the four points ``src`` (4, 2) to ``dst``, by
    ``cv2.getPerspectiveTransform``'s 8×8 system: its first eight entries, row by row
    (the ninth is 1)."""
    A = np.zeros((8, 8))
    b = np.zeros(8)
    for c in range(4):
        x, y = src[c, 0], src[c, 1]
        X, Y = dst[c, 0], dst[c, 1]
        A[c, 0], A[c, 1], A[c, 2], A[c, 6], A[c, 7] = x, y, 1.0, -x * X, -y * X
        A[c + 4, 3], A[c + 4, 4], A[c + 4, 5], A[c + 4, 6], A[c + 4, 7] = x, y, 1.0, -x * Y, -y * Y
        b[c], b[c + 4] = X, Y
    return np.linalg.solve(A, b)


@njit(cache=True, error_model="numpy")
def order_grid(pts, rows, cols, tolerance, rotations):
    """:func:`labkit.vision.grid.order_grid` for exactly ``rows * cols`` points, the
    same method and order; an empty array when any test fails (the reference then
    says which).

    ``rotations`` is :func:`labkit.vision.grid.grid_rotations` as a 2-D array.
    """
    need = rows * cols
    fail = np.empty(0, np.intp)
    hull = _hull(pts)
    m = hull.size
    if m < 4:
        return fail
    # Turn at each vertex, screen-clockwise order (the monotone chain runs
    # counter-clockwise with v up: that is clockwise on the screen).
    turn = np.empty(m)
    for j in range(m):
        p0, p1, p2 = hull[j - 1], hull[j], hull[(j + 1) % m]
        ein0, ein1 = pts[p1, 0] - pts[p0, 0], pts[p1, 1] - pts[p0, 1]
        eo0, eo1 = pts[p2, 0] - pts[p1, 0], pts[p2, 1] - pts[p1, 1]
        turn[j] = np.arctan2(ein0 * eo1 - ein1 * eo0, ein0 * eo0 + ein1 * eo1)
    four = np.sort(np.argsort(-turn)[:4])
    corners = hull[four]
    target = np.array([[0.0, 0.0], [cols - 1.0, 0.0], [cols - 1.0, rows - 1.0], [0.0, rows - 1.0]])
    order = np.empty(need, np.intp)
    for start in range(2):
        # From float32 corners, as cv2.getPerspectiveTransform reads them.
        src = np.empty((4, 2))
        for c in range(4):
            k = corners[(c + start) % 4]
            src[c, 0], src[c, 1] = np.float32(pts[k, 0]), np.float32(pts[k, 1])
        h = four_point_homography(src, target)
        counts = np.zeros(need, np.intp)
        bad = False
        for i in range(pts.shape[0]):
            x, y = pts[i, 0], pts[i, 1]
            w = h[6] * x + h[7] * y + 1.0
            if abs(w) <= 2.220446049250313e-16:
                qu = qv = 0.0
            else:
                qu = (h[0] * x + h[1] * y + h[2]) / w
                qv = (h[3] * x + h[4] * y + h[5]) / w
            nu, nv = np.rint(qu), np.rint(qv)
            if max(abs(qu - nu), abs(qv - nv)) <= tolerance and 0 <= nu < cols and 0 <= nv < rows:
                k = int(nv) * cols + int(nu)
                counts[k] += 1
                if counts[k] > 1:
                    bad = True
                    break
                order[k] = i
        if bad:
            continue
        if (counts == 1).all():
            # Among the rotations the shape allows, the one starting nearest the top-left.
            if rows == cols:
                ck = np.array([0, cols - 1, need - 1, need - cols])
            else:
                ck = np.array([0, need - 1])
            best = 0
            for r in range(1, ck.size):
                a, bb = pts[order[ck[r]]], pts[order[ck[best]]]
                if a[0] + a[1] < bb[0] + bb[1] or (a[0] + a[1] == bb[0] + bb[1] and a[1] < bb[1]):
                    best = r
            out = np.empty(need, np.intp)
            for k in range(need):
                out[k] = order[rotations[best, k]]
            return out
    return fail


@njit(cache=True, error_model="numpy")
def detect(trimmed, image, halvings, dark, min_contrast, tile, min_area, max_area, margin, ring, blocks, first,
           step, r_blocks, inner_span, plateau, min_roundness):
    """:func:`find_windows` then :func:`measure_windows` in one call (one dispatch,
    and nothing handed back to Python in between), when ``blocks`` and ``first`` are
    the matrices for the outer radius the windows get (``r_blocks``, the caller's
    guess: the last frame's).

    Returns
    -------
    status : int
        :data:`NO_CONTRAST`, :data:`NO_BLOBS`, :data:`UNUSUAL` (the blobs are measured
        one radius at a time, :func:`labkit.vision.blobs.measure`),
        :data:`OTHER_RADIUS` (the outer radius is not ``r_blocks``: measure ``ic``
        with that radius's matrices) or :data:`MEASURED`.
    lo, hi, level, at_border, R, ic, centroids, props, blobs
        As :func:`find_windows` and :func:`measure_windows` give them (empty where
        the status says they were not computed).
    """
    height, width = image.shape
    lo, hi, level, at_border, ic, outer, blobs = find_windows(trimmed, halvings, dark, width, height,
                                                              min_contrast, tile, min_area, max_area, margin, ring)
    cen = np.empty((0, 2))
    props = np.empty((7, 0))
    if hi - lo < min_contrast:
        return NO_CONTRAST, lo, hi, level, at_border, 0, ic, cen, props, blobs
    n = ic.shape[0]
    if n == 0:
        return NO_BLOBS, lo, hi, level, at_border, 0, ic, cen, props, blobs
    R = outer[0]
    if R < 2 or not (outer == R).all():
        return UNUSUAL, lo, hi, level, at_border, R, ic, cen, props, blobs
    if R != r_blocks:
        return OTHER_RADIUS, lo, hi, level, at_border, R, ic, cen, props, blobs
    cen, props = measure_windows(image, ic, R + ring, blocks, first, step, max(2, R - inner_span), margin, dark,
                                 plateau, min_area, max_area, min_roundness)
    for i in range(n):
        if props[5, i] != 0:
            return UNUSUAL, lo, hi, level, at_border, R, ic, cen, props, blobs
    return MEASURED, lo, hi, level, at_border, R, ic, cen, props, blobs


@njit(cache=True, error_model="numpy")
def grid_measures(P, areas, roundness, semi, angle, rows, cols, area_tolerance, roundness_tolerance):
    """The cheap tests of an ordered grid (:func:`labkit.vision.grid._spot_shape_outlier`),
    in one compiled call (a dozen small numpy steps would cost more than the whole
    ordering).

    With ``G`` the homography taking the lattice's four corners to the corner spots
    (``cv2.getPerspectiveTransform``'s 8×8 system) and ``w`` its third row at each node:

    * ``dev``: the largest distance, in cells, of a spot from its node's image, each
      distance divided by the local cell side ``sqrt(det G / w³)``;
    * for each spot, the relative difference of ``area · w³ / det G`` (area over the
      local cell area) and of its roundness from the grid's means;
    * for each spot, how lopsided it is for the view: its second-moment matrix ``C``
      (from ``semi``, ``roundness``, ``angle``) against ``s J Jᵀ`` plus an isotropic
      blur, with ``J`` the Jacobian of ``G`` at its node (a round spot of the plane
      seen through the local affine view) and ``s`` fitted by least squares over all
      spots: the size of the anisotropic part of the difference,
      ``sqrt(((d_uu - d_vv)/2)² + d_uv²)``, over ``trace C``.

    Returns ``(dev, worst, area_dev, round_dev, lopsided, skew, typical)`` with
    ``worst`` the spot whose larger difference, relative to its tolerance, is largest,
    ``lopsided`` the spot with the largest ``skew`` and ``typical`` the median skew.
    """
    n = rows * cols
    ck = (0, cols - 1, n - 1, n - cols)
    corners = np.array([[0.0, 0.0], [cols - 1.0, 0.0], [cols - 1.0, rows - 1.0], [0.0, rows - 1.0]])
    nodes = np.empty((4, 2))
    for c in range(4):
        nodes[c] = P[ck[c]]
    h = four_point_homography(corners, nodes)
    det = (h[0] * (h[4] - h[5] * h[7]) - h[1] * (h[3] - h[5] * h[6]) + h[2] * (h[3] * h[7] - h[4] * h[6]))
    cell = np.empty(n)
    dev = 0.0
    for k in range(n):
        X, Y = float(k % cols), float(k // cols)
        w = h[6] * X + h[7] * Y + 1.0
        u = (h[0] * X + h[1] * Y + h[2]) / w
        v = (h[3] * X + h[4] * Y + h[5]) / w
        cell[k] = abs(det / (w * w * w))
        e = max(abs(u - P[k, 0]), abs(v - P[k, 1])) / np.sqrt(cell[k])
        if e > dev:
            dev = e
    a = areas / cell
    am, rm = a.mean(), roundness.mean()
    worst, score, a_w, r_w = 0, -1.0, 0.0, 0.0
    for k in range(n):
        da, dr = abs(a[k] / am - 1.0), abs(roundness[k] / rm - 1.0)
        s = max(da / area_tolerance, dr / roundness_tolerance)
        if s > score:
            worst, score, a_w, r_w = k, s, da, dr
    # Each spot's C and J Jᵀ; the anisotropic parts ((uu - vv)/2, uv) of both, which
    # an isotropic blur leaves alone; s by least squares over the spots (none to fit
    # in a frontal view, where every J Jᵀ is isotropic: every spot must be round).
    aC = np.empty((n, 2))
    aM = np.empty((n, 2))
    trace = np.empty(n)
    for k in range(n):
        X, Y = float(k % cols), float(k // cols)
        w = h[6] * X + h[7] * Y + 1.0
        u = (h[0] * X + h[1] * Y + h[2]) / w
        v = (h[3] * X + h[4] * Y + h[5]) / w
        j00, j01 = (h[0] - u * h[6]) / w, (h[1] - u * h[7]) / w
        j10, j11 = (h[3] - v * h[6]) / w, (h[4] - v * h[7]) / w
        muu, mvv, muv = j00 * j00 + j01 * j01, j10 * j10 + j11 * j11, j00 * j10 + j01 * j11
        l0 = semi[k] * semi[k] / 4
        l1 = l0 * roundness[k] * roundness[k]
        cs, sn = np.cos(angle[k]), np.sin(angle[k])
        cuu, cvv, cuv = l0 * cs * cs + l1 * sn * sn, l0 * sn * sn + l1 * cs * cs, (l0 - l1) * cs * sn
        aC[k, 0], aC[k, 1] = (cuu - cvv) / 2, cuv
        aM[k, 0], aM[k, 1] = (muu - mvv) / 2, muv
        trace[k] = cuu + cvv
    mm = (aM * aM).sum()
    scale = (aC * aM).sum() / mm if mm > 0 else 0.0
    e = np.empty(n)
    lopsided, skew = 0, -1.0
    for k in range(n):
        e[k] = np.sqrt((aC[k, 0] - scale * aM[k, 0]) ** 2 + (aC[k, 1] - scale * aM[k, 1]) ** 2) / trace[k]
        if not np.isfinite(e[k]):
            e[k] = np.inf  # (counts as lopsided)
        if e[k] > skew:
            lopsided, skew = k, e[k]
    return dev, worst, a_w, r_w, lopsided, skew, np.median(e)


@njit(cache=True, error_model="numpy")
def detect_grid(trimmed, image, halvings, dark, min_contrast, tile, min_area, max_area, margin, ring, blocks, first,
                step, r_blocks, inner_span, plateau, min_roundness, rows, cols, tolerance, rotations, gate,
                area_tolerance, roundness_tolerance, shape_floor, shape_factor):
    """:func:`detect` then, for exactly ``rows * cols`` good spots, :func:`order_grid`
    and :func:`grid_measures`: :func:`labkit.vision.grid.detect_grid` for the usual
    frame, in one call.

    Returns
    -------
    status : int
        As :func:`detect` (:data:`OTHER_RADIUS`: measure again with the matrices of
        radius ``R``), or :data:`NOT_THE_GRID` (another count of spots, an ordering or
        a test that failed: take the reference), or :data:`GRID`.
    lo, hi, level, at_border, R, ic, centroids, props, blobs
        As :func:`detect` (so that the reference carries on from these spots).
    points : (rows*cols, 2) float64
        The grid's centroids in grid order (:data:`GRID`; empty otherwise).
    """
    status, lo, hi, level, at_border, R, ic, cen, props, blobs = detect(
        trimmed, image, halvings, dark, min_contrast, tile, min_area, max_area, margin, ring, blocks, first, step,
        r_blocks, inner_span, plateau, min_roundness)
    none = np.empty((0, 2))
    if status != MEASURED:
        return status, lo, hi, level, at_border, R, ic, cen, props, blobs, none
    good = np.flatnonzero(props[6])
    need = rows * cols
    if good.size != need:
        return NOT_THE_GRID, lo, hi, level, at_border, R, ic, cen, props, blobs, none
    pts = np.empty((need, 2))
    for k in range(need):
        pts[k] = cen[good[k]]
    order = order_grid(pts, rows, cols, tolerance, rotations)
    if order.size == 0:
        return NOT_THE_GRID, lo, hi, level, at_border, R, ic, cen, props, blobs, none
    ordered = np.empty((need, 2))
    areas = np.empty(need)
    roundness = np.empty(need)
    semi = np.empty(need)
    angle = np.empty(need)
    for k in range(need):
        i = good[order[k]]
        ordered[k] = cen[i]
        areas[k] = props[1, i]
        roundness[k] = props[2, i]
        semi[k] = props[0, i]
        angle[k] = props[4, i]
    dev, _, a_dev, r_dev, _, skew, typical = grid_measures(ordered, areas, roundness, semi, angle, rows, cols,
                                                           area_tolerance, roundness_tolerance)
    # (Each test as grid_spots makes it: passed when not above its bound.)
    lopsided = skew > max(shape_floor, shape_factor * typical)
    if not (dev <= gate and a_dev <= area_tolerance and r_dev <= roundness_tolerance) or lopsided:
        return NOT_THE_GRID, lo, hi, level, at_border, R, ic, cen, props, blobs, none
    return GRID, lo, hi, level, at_border, R, ic, cen, props, blobs, ordered


@njit(cache=True, error_model="numpy")
def track(image, pts, vel, half, matrix, mass, shape, far, low, high, jump_low, jump_high, shape_tolerance, rate,
          shape_rate):
    """:meth:`labkit.vision.GridTracker._fast_update`'s frame in one call: every
    spot measured in its window of half-size ``half`` around ``pts + vel`` (rounded),
    with the tracker's moment ``matrix``, and the frame accepted when every window lies
    inside the image, every centroid within ``far`` px of its window's centre, the
    ratio to their running means ``mass`` that the spots share (their median) within
    ``(jump_low, jump_high)``, every spot's ratio within ``(low, high)`` times that
    shared one, and every spot's shape relative to the grid's (spread over the median
    spread, anisotropy less the median one: :data:`labkit.vision.tracking.SHAPE_TOLERANCE`)
    within ``shape_tolerance`` of the running mean ``shape`` (n, 3).

    When accepted, ``vel``, ``pts``, ``mass`` and ``shape`` are updated in place (the
    running means by ``rate`` and ``shape_rate``) and the centroids returned; otherwise nothing changes
    and the answer is empty.
    """
    n = pts.shape[0]
    height, width = image.shape
    ic = np.empty((n, 2), np.intp)
    none = np.empty((0, 2))
    for i in range(n):
        u, v = np.rint(pts[i, 0] + vel[i, 0]), np.rint(pts[i, 1] + vel[i, 1])
        # (NaN compares false: refused.)
        if not (half <= u < width - half and half <= v < height - half):
            return none
        ic[i, 0], ic[i, 1] = int(u), int(v)
    cen, m, cov = sums_moments(np.dot(gather(image, ic, half, np.float32), matrix).astype(np.float64), ic)
    sh = spot_shape(cov)
    for i in range(n):
        if not (abs(cen[i, 0] - ic[i, 0]) <= far and abs(cen[i, 1] - ic[i, 1]) <= far):
            return none
    ratio = m / mass
    common = np.median(ratio)
    if not jump_low < common < jump_high:
        return none
    q = sh[:, 0] / np.median(sh[:, 0])
    e1 = sh[:, 1] - np.median(sh[:, 1])
    e2 = sh[:, 2] - np.median(sh[:, 2])
    for i in range(n):
        change = max(abs(q[i] / shape[i, 0] - 1.0), np.sqrt((e1[i] - shape[i, 1]) ** 2 + (e2[i] - shape[i, 2]) ** 2))
        if not (low < ratio[i] / common < high and change <= shape_tolerance):
            return none
    for i in range(n):
        vel[i, 0], vel[i, 1] = cen[i, 0] - pts[i, 0], cen[i, 1] - pts[i, 1]
        pts[i, 0], pts[i, 1] = cen[i, 0], cen[i, 1]
        mass[i] += rate * (m[i] - mass[i])
        shape[i, 0] += shape_rate * (q[i] - shape[i, 0])
        shape[i, 1] += shape_rate * (e1[i] - shape[i, 1])
        shape[i, 2] += shape_rate * (e2[i] - shape[i, 2])
    return cen


@njit(cache=True, error_model="numpy")
def axes_angle(uu, vv, uv):
    """Eigenvalues ``(largest, smallest)`` of the second-moment matrix ``(uu, vv, uv)``
    and the direction of the major axis (:class:`labkit.vision.moments.WindowMoments`'s
    ``axes`` and ``angle``, for one spot)."""
    mean = (uu + vv) / 2
    d = ((uu - vv) / 2) ** 2 + uv * uv
    d = np.sqrt(d if not d < 0.0 else 0.0)
    return mean + d, mean - d, 0.5 * np.arctan2(2 * uv, uu - vv)


@njit(cache=True, error_model="numpy")
def _relative_deficit(pix, plane, background, sign):
    # The deficit divided by the plane, scaled back to grey levels (the illumination
    # falls on the spot as on the paper around it).
    return sign * (plane - pix) * (background / plane)


@njit(cache=True, error_model="numpy")
def ellipse_moments(image, centre_u, centre_v, semi_major, semi_minor, angle, dark, ring, plateau):
    """:func:`labkit.vision.moments.ellipse_moments` for one spot, arguments unchecked.

    The pixels whose centres lie in the ellipse (the disc) carry the spot, those in the
    ellipse ``ring`` px wider on both axes (the annulus) the background, fitted by a
    least-squares plane ``a + b x + c y`` (normal equations: a few hundred pixels a few
    px from the centre, far from singular). The weights are the relative deficit
    ``±(plane - pixel) · a / plane``; pixels beyond the spot's plateau (``plateau``
    times its contrast beyond the background, from a first, unclipped look: its mass
    over the area of the ellipse of its weighted covariance) are clipped to it.

    Returns
    -------
    status : int
        0: measured; 1: the ellipse's bounding box reaches out of the image; 2: its
        clipped weights sum to zero or less (no spot).
    u, v, mass, uu, vv, uv : float
        The centroid (about the rounded centre ``(cu, cv)``, then shifted back), the
        weights' sum and their central second moments.
    """
    height, width = image.shape
    cu, cv = int(np.rint(centre_u)), int(np.rint(centre_v))
    h = int(np.ceil(semi_major + ring))
    c, s = np.cos(angle), np.sin(angle)
    # The ellipse's own bounding box must lie inside the image; its annulus may not.
    eu = np.sqrt((semi_major * c) ** 2 + (semi_minor * s) ** 2)
    ev = np.sqrt((semi_major * s) ** 2 + (semi_minor * c) ** 2)
    if cu - eu < 0 or cv - ev < 0 or cu + eu > width - 1 or cv + ev > height - 1:
        return 1, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan
    u0, u1 = max(cu - h, 0), min(cu + h, width - 1)
    v0, v1 = max(cv - h, 0), min(cv + h, height - 1)
    cap = (u1 - u0 + 1) * (v1 - v0 + 1)
    xd = np.empty(cap)
    yd = np.empty(cap)
    pd = np.empty(cap)
    nd = 0
    # Normal equations of the annulus's plane: sums of 1, x, y, xx, yy, xy and of the
    # pixels times 1, x, y.
    s1 = sx = sy = sxx = syy = sxy = si = sxi = syi = 0.0
    for v in range(v0, v1 + 1):
        y = float(v - cv)
        row = image[v]
        for u in range(u0, u1 + 1):
            x = float(u - cu)
            xr, yr = x * c + y * s, -x * s + y * c
            p = float(row[u])
            if (xr / semi_major) ** 2 + (yr / semi_minor) ** 2 <= 1:
                xd[nd], yd[nd], pd[nd] = x, y, p
                nd += 1
            elif (xr / (semi_major + ring)) ** 2 + (yr / (semi_minor + ring)) ** 2 <= 1:
                s1 += 1.0
                sx += x
                sy += y
                sxx += x * x
                syy += y * y
                sxy += x * y
                si += p
                sxi += x * p
                syi += y * p
    a0, a1, a2 = _solve3(s1, sx, sy, sxx, sxy, syy, si, sxi, syi)
    sign = 1.0 if dark else -1.0
    # A first, unclipped look: the spot's contrast, hence its plateau level.
    m0 = 0.0
    wsum = w2 = wx = wy = 0.0
    for k in range(nd):
        w = _relative_deficit(pd[k], a0 + a1 * xd[k] + a2 * yd[k], a0, sign)
        m0 += w
        wc = max(w, 1e-9)
        wsum += wc
        w2 += wc * wc
        wx += wc * xd[k]
        wy += wc * yd[k]
    if m0 > 0:
        # numpy.cov with these aweights (ddof 1).
        ax, ay = wx / wsum, wy / wsum
        cxx = cyy = cxy = 0.0
        for k in range(nd):
            wc = max(_relative_deficit(pd[k], a0 + a1 * xd[k] + a2 * yd[k], a0, sign), 1e-9)
            dx, dy = xd[k] - ax, yd[k] - ay
            cxx += dx * dx * wc
            cyy += dy * dy * wc
            cxy += dx * dy * wc
        fact = wsum - w2 / wsum
        if not fact > 0:
            fact = 0.0
        det = (cxx / fact) * (cyy / fact) - (cxy / fact) ** 2
    else:
        det = 1.0
    area = 4 * np.pi * np.sqrt(det if not det < 0.0 else 0.0)
    level = a0 - sign * plateau * m0 / area
    m0 = mx = my = 0.0
    w = np.empty(nd)
    for k in range(nd):
        p = max(pd[k], level) if dark else min(pd[k], level)
        w[k] = _relative_deficit(p, a0 + a1 * xd[k] + a2 * yd[k], a0, sign)
        m0 += w[k]
        mx += w[k] * xd[k]
        my += w[k] * yd[k]
    if m0 <= 0:
        return 2, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan
    dx, dy = mx / m0, my / m0
    uu = vv = uv = 0.0
    for k in range(nd):
        ex, ey = xd[k] - dx, yd[k] - dy
        uu += w[k] * ex * ex
        vv += w[k] * ey * ey
        uv += w[k] * ex * ey
    return 0, cu + dx, cv + dy, m0, uu / m0, vv / m0, uv / m0


@njit(cache=True, error_model="numpy")
def _solve3(s1, sx, sy, sxx, sxy, syy, b0, b1, b2):
    # The symmetric 3×3 system [[s1, sx, sy], [sx, sxx, sxy], [sy, sxy, syy]] a = b,
    # by Cramer's rule.
    c00 = sxx * syy - sxy * sxy
    c01 = sy * sxy - sx * syy
    c02 = sx * sxy - sy * sxx
    det = s1 * c00 + sx * c01 + sy * c02
    c11 = s1 * syy - sy * sy
    c12 = sx * sy - s1 * sxy
    c22 = s1 * sxx - sx * sx
    return ((c00 * b0 + c01 * b1 + c02 * b2) / det, (c01 * b0 + c11 * b1 + c12 * b2) / det,
            (c02 * b0 + c12 * b1 + c22 * b2) / det)


@njit(cache=True, error_model="numpy")
def refine_crowded(image, cen, mass, cov, semi, crowded, margin, dark, ring, plateau, rounds):
    """:func:`labkit.vision.blobs.refine_crowded`'s loop: every crowded spot
    re-measured by :func:`ellipse_moments` over ``rounds`` rounds, each over the
    ellipse of the last round's moments (semi-axes ``2 sqrt`` of its eigenvalues plus
    ``margin``, the minor one at least ``1 + margin``).

    ``cen`` (n, 2), ``mass`` (n,), ``cov`` (n, 3) and ``semi`` (n,) are updated in
    place; a spot with no usable moments gets a NaN mass (and keeps the rest). Returns
    ``inside`` (n,) bool: False for a spot whose ellipse reached out of the image or
    held no spot.
    """
    n = cen.shape[0]
    inside = np.ones(n, np.bool_)
    for i in range(n):
        if not crowded[i]:
            continue
        u, v, m = cen[i, 0], cen[i, 1], mass[i]
        uu, vv, uv = cov[i, 0], cov[i, 1], cov[i, 2]
        for _ in range(rounds):
            l0, l1, angle = axes_angle(uu, vv, uv)
            a = 2 * np.sqrt(l0 if not l0 < 0.0 else 0.0)
            b = 2 * np.sqrt(l1 if not l1 < 0.0 else 0.0)
            if not (np.isfinite(u) and np.isfinite(v) and np.isfinite(a) and np.isfinite(b)):
                m = np.nan  # an empty window: nothing to fit, and the final test drops it
                break
            status, nu, nv, nm, nuu, nvv, nuv = ellipse_moments(image, u, v, a + margin, max(b, 1.0) + margin,
                                                                angle, dark, ring, plateau)
            if status != 0:
                # The spot (not only its window) reaches out of the image, or holds none.
                inside[i] = False
                break
            u, v, m, uu, vv, uv = nu, nv, nm, nuu, nvv, nuv
        cen[i, 0], cen[i, 1], mass[i] = u, v, m
        cov[i, 0], cov[i, 1], cov[i, 2] = uu, vv, uv
        l0 = axes_angle(uu, vv, uv)[0]
        semi[i] = 2 * np.sqrt(l0 if not l0 < 0.0 else 0.0)
    return inside


@njit(cache=True, error_model="numpy")
def lattice_labels(centres, sizes, depths, neighbour, alike):
    """The groups of :func:`labkit.vision._ordering.lattice_groups`, as a label per spot.

    Spots ``i`` and ``j`` are linked when at most ``neighbour`` times the smaller of
    their own spacings apart (each the mean distance to its two nearest spots) and
    their ``sizes`` (and ``depths``, unless empty) within a factor ``alike``; spots with
    fewer than two links are left out until none is (the graph's 2-core, whatever the
    order of leaving); the rest are labelled by connected group, the groups numbered
    in the order of their first spot. Returns the labels (-1: left out) and the number
    of groups. Needs three spots or more.
    """
    n = centres.shape[0]
    d = np.empty((n, n))
    own = np.empty(n)
    for i in range(n):
        a, b = np.inf, np.inf
        for j in range(n):
            if j == i:
                d[i, j] = np.inf
                continue
            d[i, j] = np.sqrt((centres[i, 0] - centres[j, 0]) ** 2 + (centres[i, 1] - centres[j, 1]) ** 2)
            if d[i, j] < a:
                a, b = d[i, j], a
            elif d[i, j] < b:
                b = d[i, j]
        own[i] = (a + b) / 2
    link = np.zeros((n, n), np.bool_)
    degree = np.zeros(n, np.int64)
    for i in range(n):
        for j in range(i + 1, n):
            ok = d[i, j] <= neighbour * min(own[i], own[j])
            ok = ok and max(sizes[i], sizes[j]) <= alike * min(sizes[i], sizes[j])
            if depths.size:
                ok = ok and max(depths[i], depths[j]) <= alike * min(depths[i], depths[j])
            if ok:
                link[i, j] = link[j, i] = True
                degree[i] += 1
                degree[j] += 1
    label = np.full(n, -2, np.int64)  # -2: not yet labelled, -1: left out
    todo = np.empty(n, np.int64)
    end = 0
    for i in range(n):
        if degree[i] < 2:
            label[i] = -1
            todo[end] = i
            end += 1
    head = 0
    while head < end:
        i = todo[head]
        head += 1
        for j in range(n):
            if link[i, j] and label[j] != -1:
                degree[j] -= 1
                if degree[j] < 2:
                    label[j] = -1
                    todo[end] = j
                    end += 1
    groups = 0
    for start in range(n):
        if label[start] != -2:
            continue
        label[start] = groups
        todo[0] = start
        head, end = 0, 1
        while head < end:
            i = todo[head]
            head += 1
            for j in range(n):
                if link[i, j] and label[j] == -2:
                    label[j] = groups
                    todo[end] = j
                    end += 1
        groups += 1
    return label, groups
