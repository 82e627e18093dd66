/* shellmesh: the AOF field, flux of grad phi through the 26-neighbour cube of every node
 * (report section 3, eq. 12-13; sign convention in aof.h). Parallel over z-chunks; each
 * thread keeps a ring of three z-slices of node gradients, so every gradient is computed
 * about once and no full gradient grid is stored. */
#include "aof.h"
#include "alloc.h"
#include <math.h>
#include <omp.h>

static float phi_at(const sm_grid *g, int i, int j, int k)
{
    return g->phi[(size_t)i + (size_t)g->nx * ((size_t)j + (size_t)g->ny * (size_t)k)];
}

/* Central-difference gradient of phi at every node of z-slice k (one-sided on the border)
 * into out[3 * (i + nx * j)]. */
static void grad_slice(const sm_grid *g, int k, float *out)
{
    const int nx = g->nx, ny = g->ny, nz = g->nz;
    const int k0 = k > 0 ? k - 1 : k, k1 = k < nz - 1 ? k + 1 : k;
    const double inv = 1.0 / g->h;
    for (int j = 0; j < ny; j++) {
        const int j0 = j > 0 ? j - 1 : j, j1 = j < ny - 1 ? j + 1 : j;
        for (int i = 0; i < nx; i++) {
            const int i0 = i > 0 ? i - 1 : i, i1 = i < nx - 1 ? i + 1 : i;
            float *o = out + 3 * ((size_t)i + (size_t)nx * (size_t)j);
            o[0] = i1 > i0 ? (float)((phi_at(g, i1, j, k) - phi_at(g, i0, j, k)) * inv / (i1 - i0)) : 0.0f;
            o[1] = j1 > j0 ? (float)((phi_at(g, i, j1, k) - phi_at(g, i, j0, k)) * inv / (j1 - j0)) : 0.0f;
            o[2] = k1 > k0 ? (float)((phi_at(g, i, j, k1) - phi_at(g, i, j, k0)) * inv / (k1 - k0)) : 0.0f;
        }
    }
}

/* Flux sum at the interior nodes of slice k from the gradient slices below, at and above. */
static void flux_slice(const sm_grid *g, int k, const float *const s[3], float *f)
{
    const int nx = g->nx, ny = g->ny;
    static const double w[4] = {0.0, 1.0, 0.70710678118654752, 0.57735026918962576};
    float *row = f + (size_t)nx * (size_t)ny * (size_t)k;
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++) {
            double sum = 0.0;
            if (i == 0 || j == 0 || i == nx - 1 || j == ny - 1) {
                row[(size_t)i + (size_t)nx * (size_t)j] = 0.0f;
                continue;
            }
            for (int dk = -1; dk <= 1; dk++)
                for (int dj = -1; dj <= 1; dj++)
                    for (int di = -1; di <= 1; di++) {
                        const int nz_axes = (di != 0) + (dj != 0) + (dk != 0);
                        const float *a;
                        if (!nz_axes)
                            continue;
                        a = s[dk + 1] + 3 * ((size_t)(i + di) + (size_t)nx * (size_t)(j + dj));
                        sum += w[nz_axes] * (di * (double)a[0] + dj * (double)a[1] + dk * (double)a[2]);
                    }
            row[(size_t)i + (size_t)nx * (size_t)j] = (float)(sum / 26.0);
        }
}

sm_status sm_aof_build(const sm_grid *sdf, int threads, const sm_progress *p, sm_grid **out,
                       sm_report *r)
{
    sm_status st = SM_OK;
    sm_grid *f = NULL;
    float *buf = NULL;
    size_t n, slice;
    int nt, chunk, nchunks;
    volatile int canceled = 0;

    *out = NULL;
    if (!sdf || !sdf->phi || sdf->nx < 1 || sdf->ny < 1 || sdf->nz < 1 || !(sdf->h > 0)) {
        sm_report_error(r, "aof: invalid distance field");
        return SM_EINVAL;
    }
    nt = threads > 0 ? threads : omp_get_max_threads();
    if (nt < 1)
        nt = 1;
    n = (size_t)sdf->nx * (size_t)sdf->ny * (size_t)sdf->nz;
    slice = (size_t)sdf->nx * (size_t)sdf->ny;
    f = sm_calloc_array(1, sizeof *f);
    if (!f) {
        st = SM_ENOMEM;
        goto done;
    }
    *f = *sdf;
    f->phi = sm_malloc_array(n, sizeof(float));
    /* three gradient slices (3 floats per node) per thread */
    buf = sm_malloc_array((size_t)nt * 9, slice * sizeof(float));
    if (!f->phi || !buf) {
        st = SM_ENOMEM;
        goto done;
    }
    sm_progress_update(p, "aof", 0.0);
    chunk = sdf->nz / (4 * nt);
    if (chunk < 4)
        chunk = 4;
    nchunks = (sdf->nz + chunk - 1) / chunk;
#pragma omp parallel num_threads(nt)
    {
        float *ring = buf + (size_t)omp_get_thread_num() * 9 * slice;
#pragma omp for schedule(dynamic, 1)
        for (int c = 0; c < nchunks; c++) {
            const int kb = c * chunk, ke = kb + chunk < sdf->nz ? kb + chunk : sdf->nz;
            float *s[3] = {ring, ring + 3 * slice, ring + 6 * slice};
            if (canceled)
                continue;
            for (int k = kb; k < ke; k++) {
                if (k == 0 || k == sdf->nz - 1) {
                    for (size_t x = 0; x < slice; x++)
                        f->phi[slice * (size_t)k + x] = 0.0f;
                    continue;
                }
                if (k == kb || k == 1) {
                    grad_slice(sdf, k - 1, s[0]);
                    grad_slice(sdf, k, s[1]);
                } else {
                    /* rotate: below <- at, at <- above */
                    float *t = s[0];
                    s[0] = s[1];
                    s[1] = s[2];
                    s[2] = t;
                }
                grad_slice(sdf, k + 1, s[2]);
                flux_slice(sdf, k, (const float *const *)s, f->phi);
            }
            if (sm_progress_canceled(p))
                canceled = 1;
        }
    }
    if (canceled) {
        st = SM_ECANCELED;
        goto done;
    }
    sm_progress_update(p, "aof", 1.0);
done:
    sm_free(buf);
    if (st == SM_OK) {
        *out = f;
    } else {
        if (st == SM_ENOMEM)
            sm_report_error(r, "aof: out of memory for a %d x %d x %d field", sdf->nx, sdf->ny,
                            sdf->nz);
        else if (st == SM_ECANCELED)
            sm_report_error(r, "aof: canceled");
        sm_grid_destroy(f);
    }
    return st;
}
