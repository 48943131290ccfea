/* server/pool.c: the bounded worker pool.
 *
 * DESIGN
 * Workers (config `workers`) run two kinds of work:
 *  1. interactive tasks, queued by HTTP threads for requests that need
 *     numerics (distance, nearest, map, nearest-by-mesh). FIFO, bounded by
 *     `queue_size`: pool_submit() fails when it is full and the HTTP thread
 *     answers 503 with Retry-After, so nothing ever blocks forever. Each task
 *     has a deadline; a task that waited past it runs with canceled = true
 *     and answers 504 without computing.
 *  2. background work: eigen-systems of uploaded shapes and matrix jobs.
 *     Their queue is durable (the shapes and jobs tables), so the pool only
 *     keeps a "maybe pending" flag; an idle worker calls background_fn,
 *     which claims one item in SQLite or reports there was none. At most
 *     pool_background_limit() workers (workers - 1, at least 1) do
 *     background work at once, so with two or more workers one is always
 *     free for interactive requests. Idle workers also poll every second,
 *     which picks up jobs whose retry time came.
 * Interactive tasks go first. ARPACK is serialised inside core
 * (sl2/eigen.h), CHOLMOD and the sign searches run in parallel.
 *
 * Locking: g.mu guards every field of g; task fields belong to the pool
 * between pool_submit() and the call of task->fn.
 */
#include <pthread.h>
#include <stdlib.h>
#include <time.h>

#include "specl2d.h"

static struct {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    task *head, *tail;
    size_t depth, cap;
    int active;
    int bg_active, bg_limit;
    unsigned long bg_gen; /* bumped by pool_kick() */
    bool bg_pending;
    bool stopping;
    background_fn bg;
    pthread_t *threads;
    int nthreads;
} g = {.mu = PTHREAD_MUTEX_INITIALIZER, .cv = PTHREAD_COND_INITIALIZER};

static void *
worker_main(void *unused)
{
    (void)unused;
    pthread_mutex_lock(&g.mu);
    for (;;) {
        if (g.head) {
            task *t = g.head;
            g.head = t->next;
            if (!g.head) {
                g.tail = NULL;
            }
            g.depth--;
            g.active++;
            bool canceled = g.stopping || (t->deadline > 0 && now_s() > t->deadline);
            pthread_mutex_unlock(&g.mu);
            t->fn(t, canceled);
            pthread_mutex_lock(&g.mu);
            g.active--;
            continue;
        }
        if (g.stopping) {
            break;
        }
        if (g.bg && g.bg_pending && g.bg_active < g.bg_limit) {
            unsigned long gen = g.bg_gen;
            g.bg_active++;
            pthread_mutex_unlock(&g.mu);
            bool did = g.bg();
            pthread_mutex_lock(&g.mu);
            g.bg_active--;
            if (!did && gen == g.bg_gen) {
                g.bg_pending = false;
            }
            continue;
        }
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        ts.tv_sec += 1;
        if (pthread_cond_timedwait(&g.cv, &g.mu, &ts) != 0) {
            g.bg_pending = true; /* periodic poll: retry times of waiting jobs */
        }
    }
    pthread_mutex_unlock(&g.mu);
    return NULL;
}

int
pool_start(int workers, int queue_size, background_fn bg)
{
    g.cap = (size_t)queue_size;
    g.bg = bg;
    g.bg_limit = workers > 1 ? workers - 1 : 1;
    g.bg_pending = true;
    g.threads = calloc((size_t)workers, sizeof *g.threads);
    if (!g.threads) {
        return -1;
    }
    for (int i = 0; i < workers; i++) {
        if (pthread_create(&g.threads[i], NULL, worker_main, NULL) != 0) {
            log_msg(LOG_ERROR, "cannot start worker thread %d", i);
            pool_stop();
            return -1;
        }
        g.nthreads++;
    }
    return 0;
}

int
pool_submit(task *t, void (*before)(void *), void *before_arg)
{
    pthread_mutex_lock(&g.mu);
    if (g.stopping || g.depth >= g.cap) {
        pthread_mutex_unlock(&g.mu);
        return -1;
    }
    if (before) {
        before(before_arg);
    }
    t->next = NULL;
    if (g.tail) {
        g.tail->next = t;
    } else {
        g.head = t;
    }
    g.tail = t;
    g.depth++;
    pthread_cond_signal(&g.cv);
    pthread_mutex_unlock(&g.mu);
    return 0;
}

void
pool_kick(void)
{
    pthread_mutex_lock(&g.mu);
    g.bg_gen++;
    g.bg_pending = true;
    pthread_cond_broadcast(&g.cv);
    pthread_mutex_unlock(&g.mu);
}

size_t
pool_queue_depth(void)
{
    pthread_mutex_lock(&g.mu);
    size_t d = g.depth;
    pthread_mutex_unlock(&g.mu);
    return d;
}

int
pool_active(void)
{
    pthread_mutex_lock(&g.mu);
    int a = g.active + g.bg_active;
    pthread_mutex_unlock(&g.mu);
    return a;
}

bool
pool_stopping(void)
{
    pthread_mutex_lock(&g.mu);
    bool s = g.stopping;
    pthread_mutex_unlock(&g.mu);
    return s;
}

int
pool_background_limit(void)
{
    return g.bg_limit;
}

void
pool_stop(void)
{
    errors_server_stopping(); /* before anything is canceled */
    pthread_mutex_lock(&g.mu);
    g.stopping = true;
    pthread_cond_broadcast(&g.cv);
    pthread_mutex_unlock(&g.mu);
    for (int i = 0; i < g.nthreads; i++) {
        pthread_join(g.threads[i], NULL);
    }
    free(g.threads);
    g.threads = NULL;
    g.nthreads = 0;
}
