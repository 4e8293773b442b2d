/* Dijkstra's algorithm on an 8-connected occupancy grid, and the straightened walk back along
 * its shortest-path tree: the compiled engine of optsample.planning.astar's plain search
 * (optsample/planning/grid_kernel.py loads it; docs/performance.md, "A*").
 *
 * The grid: blocked[i * nx + j] != 0 is a wall; a node moves to its 8 neighbours, at cost 1
 * (orthogonal) or `diag` (diagonal), a diagonal move only when both orthogonal cells it passes
 * are free. The same graph as optsample.planning.astar._structure's CSR matrix.
 *
 * The result is scipy.sparse.csgraph.dijkstra's on that matrix (with return_predecessors and
 * limit), bit for bit. The distances: both relax with next = dist[u] + w, keep it only when it
 * is strictly smaller and at most the limit, and settle nodes in nondecreasing distance, so
 * dist[v] is the least dist[u] + w over v's neighbours (one settled after v cannot lower it): one
 * value whatever the queue. The predecessor: scipy's is the first settled neighbour that gives
 * that value; its priority queue (scipy 1.17) settles the one of least distance first, and of
 * two at exactly the same distance the larger node (scipy versions with Fibonacci heaps may take
 * the other of two such). This kernel picks that neighbour explicitly, so its predecessors do not
 * depend on the order it settles nodes in (tests/test_grid_kernel.py compares them with scipy's).
 *
 * All memory is the caller's; nothing is kept between calls (reentrant, no globals).
 */
#include <math.h>
#include <stdint.h>

#define NULL_IDX (-9999) /* scipy's predecessor of an unreached node */
#define NONE (-1)    /* queued: in no bucket */
#define SETTLED (-2) /* queued: settled */

/* Single-source Dijkstra from node s, stopped at `limit` (INFINITY for none).
 *
 * A bucket queue instead of a heap (Dial's algorithm with buckets one step wide): every move
 * costs at least 1, so a node whose distance lies in [k, k + 1) is reached only from nodes of
 * smaller buckets, and once the buckets below k are done the nodes of bucket k have their final
 * distances and may be settled in any order. A move costs less than 2, so only the buckets k,
 * k + 1 and k + 2 hold nodes at a time: three lists, used in turn. Rounding keeps this exact:
 * fl(d + 1) >= k + 1 for d >= k. The order within a bucket is not scipy's, so the predecessor
 * is chosen explicitly, as scipy's comes out (header).
 *
 * dist (n doubles): distances (grid steps), INFINITY where not reached.
 * pred (n int32): predecessors, NULL_IDX at s and where not reached.
 * work (4 n int32): work space (three bucket lists, and each node's queued bucket).
 * Returns the number of nodes settled (those with a finite distance). */
int64_t osm_grid_dijkstra(const uint8_t *blocked, int32_t ny, int32_t nx, int32_t s,
                          double limit, double diag, double *dist, int32_t *pred,
                          int32_t *work)
{
    const int64_t n = (int64_t)ny * nx;
    int32_t *list[3] = {work, work + n, work + 2 * n};
    int32_t *queued = work + 3 * n; /* the bucket (mod 3) a node was last put in, or NONE */
    int64_t len[3] = {0, 0, 0};
    for (int64_t k = 0; k < n; k++) {
        dist[k] = INFINITY;
        pred[k] = NULL_IDX;
        queued[k] = NONE;
    }
    if (s < 0 || s >= n || blocked[s]) return 0;
    int64_t settled = 0;
    dist[s] = 0.0;
    list[0][len[0]++] = s;
    queued[s] = 0;
    int64_t bucket = 0;
    int idle = 0; /* consecutive empty buckets: three means none is left */
    while (idle < 3) {
        const int b = (int)(bucket % 3);
        if (len[b] == 0) {
            idle++;
            bucket++;
            continue;
        }
        idle = 0;
        int32_t *cur = list[b];
        for (int64_t q = 0; q < len[b]; q++) {
            const int32_t u = cur[q];
            if (queued[u] != b) continue; /* settled already, or moved to a lower bucket */
            queued[u] = SETTLED;
            settled++;
            const double du = dist[u];
            const int32_t ui = u / nx, uj = u - ui * nx;
            const int up = ui > 0 && !blocked[u - nx];
            const int down = ui < ny - 1 && !blocked[u + nx];
            const int left = uj > 0 && !blocked[u - 1];
            const int right = uj < nx - 1 && !blocked[u + 1];
            int32_t nb[8];
            double w[8];
            int m = 0;
            if (up) { nb[m] = u - nx; w[m++] = 1.0; }
            if (down) { nb[m] = u + nx; w[m++] = 1.0; }
            if (left) { nb[m] = u - 1; w[m++] = 1.0; }
            if (right) { nb[m] = u + 1; w[m++] = 1.0; }
            if (up && left && !blocked[u - nx - 1]) { nb[m] = u - nx - 1; w[m++] = diag; }
            if (up && right && !blocked[u - nx + 1]) { nb[m] = u - nx + 1; w[m++] = diag; }
            if (down && left && !blocked[u + nx - 1]) { nb[m] = u + nx - 1; w[m++] = diag; }
            if (down && right && !blocked[u + nx + 1]) { nb[m] = u + nx + 1; w[m++] = diag; }
            for (int k = 0; k < m; k++) {
                const int32_t v = nb[k];
                if (queued[v] == SETTLED) continue;
                const double next = du + w[k];
                if (!(next <= limit)) continue;
                const double dv = dist[v];
                if (next > dv) continue;
                if (next == dv) { /* the same distance: scipy's parent (header) */
                    const double dp = dist[pred[v]];
                    if (du < dp || (du == dp && u > pred[v])) pred[v] = u;
                    continue;
                }
                dist[v] = next;
                pred[v] = u;
                const int nbk = (int)(((int64_t)next) % 3);
                if (queued[v] != nbk) {
                    list[nbk][len[nbk]++] = v;
                    queued[v] = nbk;
                }
            }
        }
        len[b] = 0;
        bucket++;
    }
    return settled;
}

/* The straightened shortest path from s to g, written from g back to s into chain (at most n
 * entries): optsample.planning.astar._straight_chain with g(v) = dist[v]. Walking back from g,
 * keep the current direction while its next cell is a parent on a shortest path
 * (|dist[w] + step - dist[u]| <= tol, a diagonal only with both corner cells free), else take
 * the predecessor.
 *
 * Returns the chain's length, or -1 when it would exceed cap or meets a node without a
 * predecessor before s (pred not a shortest-path tree to s). */
int64_t osm_grid_walk(const uint8_t *blocked, int32_t ny, int32_t nx, double diag,
                      const double *dist, const int32_t *pred, int32_t s, int32_t g,
                      int64_t *chain, int64_t cap)
{
    const double tol = 1e-9 * (1.0 + fabs(dist[g] - dist[s]));
    int64_t m = 0;
    int32_t v = g;
    if (m >= cap) return -1;
    chain[m++] = g;
    while (v != s) {
        int32_t u = pred[v];
        if (u < 0) return -1;
        const int32_t ui = u / nx, uj = u - ui * nx;
        const int32_t vi = v / nx, vj = v - vi * nx;
        const int32_t di = vi - ui, dj = vj - uj;
        if (m >= cap) return -1;
        chain[m++] = u;
        double gu = dist[u];
        const int32_t o = v - u;
        int32_t k = di > 0 ? ui : (di < 0 ? ny - 1 - ui : nx);
        if (dj) {
            int32_t kj = dj > 0 ? uj : nx - 1 - uj;
            if (kj < k) k = kj;
        }
        if (di && dj) {
            while (k) {
                const int32_t w = u - o;
                const double gw = dist[w];
                if (fabs(gw + diag - gu) > tol || blocked[w + dj] || blocked[u - dj]) break;
                if (m >= cap) return -1;
                chain[m++] = w;
                u = w;
                gu = gw;
                k--;
            }
        } else {
            while (k) {
                const int32_t w = u - o;
                const double gw = dist[w];
                if (fabs(gw + 1.0 - gu) > tol) break;
                if (m >= cap) return -1;
                chain[m++] = w;
                u = w;
                gu = gw;
                k--;
            }
        }
        v = u;
    }
    return m;
}
