/* server/main.c: specl2d, the specl2 shape database daemon.
 *
 *   specl2d [--db FILE] [--listen ADDR:PORT] [--config FILE] [--port-file FILE]
 *   specl2d token create --db FILE --scope read|write|admin
 *   specl2d token list --db FILE
 *   specl2d token revoke --db FILE ID|TOKEN
 *
 * Startup: defaults, then the config file, then the options; open the
 * database (creating it with the schema, or upgrading it in place), put
 * interrupted work back in the queue, start the worker pool, then listen.
 * The first line on stdout is "listening on ADDR:PORT" (the real port when
 * --listen asks for port 0); --port-file writes the port alone to a file.
 * SIGTERM/SIGINT stop it cleanly: stop accepting, cancel or finish what
 * runs, close.
 */
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <sys/stat.h>
#include <limits.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/resource.h>
#include <unistd.h>

#include "specl2d.h"

/* OpenBLAS's global thread count: the worker pool provides the
 * parallelism, so BLAS inside one solve runs single-threaded. */
void openblas_set_num_threads(int num_threads);

#define TOKEN_USAGE                                                                        \
    "specl2d token create --db FILE --scope read|write|admin\n"                             \
    "       specl2d token list --db FILE\n"                                                  \
    "       specl2d token revoke --db FILE ID|TOKEN\n"

static void
usage(FILE *f)
{
    fprintf(f,
            "usage: specl2d [--db FILE] [--listen ADDR:PORT] [--config FILE] [--port-file FILE]\n"
            "       " TOKEN_USAGE
            "\n"
            "  --db FILE          SQLite database (default ./specl2.db; created on first start)\n"
            "  --listen ADDR:PORT address to listen on (default 127.0.0.1:8080; port 0 = any free)\n"
            "  --config FILE      settings file (see etc/specl2d.conf)\n"
            "  --port-file FILE   write the port listened on to FILE once listening\n"
            "  -h, --help         print this help (specl2d token --help: the token commands)\n"
            "  --version          print the version\n");
}

static void
token_help(void)
{
    printf("usage: " TOKEN_USAGE
           "\n"
           "  create   make a token, print it once (the database keeps only its SHA-256 hash)\n"
           "           and store it; once any token exists, uploads, renames and relabels\n"
           "           (PATCH), deletes and jobs need 'Authorization: Bearer TOKEN', and\n"
           "           reads too with auth_reads = yes\n"
           "  --scope  read: the reads; write: reads and all of the above; admin: all\n"
           "           of that (scopes are ordered admin > write > read; no request needs\n"
           "           more than write today)\n"
           "  list     every token's ID, scope and creation time (never the token)\n"
           "  revoke   delete a token, named by its ID (the 16 hex digits after sl2_ in the\n"
           "           token) or by the token itself; a running daemon refuses it at once,\n"
           "           and with no token left the daemon is open again\n"
           "  --db     the daemon's database (create makes it if it does not exist)\n");
}

static int
cmd_token(int argc, char **argv)
{
    for (int i = 2; i < argc; i++) {
        if (strcmp(argv[i], "--db") == 0 || strcmp(argv[i], "--scope") == 0) {
            i++; /* its value, whatever it reads (--db -h is a file named -h) */
        } else if (strcmp(argv[i], "-h") == 0 || strcmp(argv[i], "--help") == 0) {
            token_help();
            return 0;
        }
    }
    const char *sub = argc >= 3 ? argv[2] : "";
    bool create = strcmp(sub, "create") == 0, list = strcmp(sub, "list") == 0,
         revoke = strcmp(sub, "revoke") == 0;
    if (!create && !list && !revoke) {
        fprintf(stderr, "specl2d: usage: " TOKEN_USAGE);
        return 2;
    }
    const char *dbpath = NULL, *which = NULL;
    int scope = -1;
    for (int i = 3; i < argc; i++) {
        if ((strcmp(argv[i], "--db") == 0 || (create && strcmp(argv[i], "--scope") == 0)) && i + 1 >= argc) {
            fprintf(stderr, "specl2d: token %s: %s needs a value\n", sub, argv[i]);
            return 2;
        }
        if ((strcmp(argv[i], "--db") == 0 && dbpath) || (strcmp(argv[i], "--scope") == 0 && scope >= 0)) {
            fprintf(stderr, "specl2d: token %s: %s is given twice; give it once\n", sub, argv[i]);
            return 2;
        }
        if (strcmp(argv[i], "--db") == 0 && i + 1 < argc) {
            dbpath = argv[++i];
        } else if (create && strcmp(argv[i], "--scope") == 0 && i + 1 < argc) {
            scope = scope_parse(argv[++i]);
            if (scope < 0) {
                fprintf(stderr, "specl2d: --scope must be read, write or admin, not '%s'\n", argv[i]);
                return 2;
            }
        } else if (revoke && !which && argv[i][0] != '-') {
            which = argv[i];
        } else {
            fprintf(stderr, "specl2d: token %s: unexpected argument '%s'; usage: " TOKEN_USAGE, sub, argv[i]);
            return 2;
        }
    }
    if (!dbpath || (create && scope < 0) || (revoke && !which)) {
        fprintf(stderr, "specl2d: token %s needs %s\n", sub,
                create ? "--db FILE and --scope read|write|admin" : revoke ? "--db FILE and the token's ID (or the token)" : "--db FILE");
        return 2;
    }
    if (access(dbpath, F_OK) != 0 && !create) {
        fprintf(stderr, "specl2d: %s: no such database\n", dbpath);
        return 2;
    }
    char msg[512];
    db *d = db_open(dbpath, 10000, msg, sizeof msg);
    if (!d) {
        fprintf(stderr, "specl2d: %s\n", msg);
        return 1;
    }
    if (db_migrate(d, msg, sizeof msg) < 0) {
        fprintf(stderr, "specl2d: %s\n", msg);
        db_close(d);
        return 1;
    }
    int rc = 0;
    if (create) {
        char token[128];
        if (tokens_create(d, scope, token, sizeof token, msg, sizeof msg) != 0) {
            fprintf(stderr, "specl2d: %s\n", msg);
            rc = 1;
        } else {
            printf("%s\n", token);
        }
    } else if (list) {
        int n = tokens_list(d, stdout, msg, sizeof msg);
        if (n < 0) {
            fprintf(stderr, "specl2d: %s\n", msg);
            rc = 1;
        } else if (n == 0) {
            fprintf(stderr, "specl2d: no tokens: the daemon is open to every client\n");
        }
    } else {
        int r = tokens_revoke(d, which, msg, sizeof msg);
        if (r != 0) {
            fprintf(stderr, "specl2d: token revoke: %s\n", msg);
            rc = r < 0 ? 1 : 2;
        } else if (!tokens_any(d)) {
            fprintf(stderr, "specl2d: revoked; no tokens are left, so the daemon is open to every client again\n");
        }
    }
    db_close(d);
    return rc;
}

/* An exclusive lock on DB.lock (flock, released when the process ends,
 * however it ends), holding the pid of the daemon that has it. */
static int
lock_database(const char *db_path, char *msg, size_t msglen)
{
    /* by the database's real path: a symlink or another spelling of the
     * same file (./x.db, /srv/x.db -> /var/lib/x.db) takes the same lock */
    char real[PATH_MAX], path[PATH_MAX + 8];
    if (!realpath(db_path, real)) {
        /* not created yet: its directory's real path and its name */
        char dir[PATH_MAX], rdir[PATH_MAX];
        snprintf(dir, sizeof dir, "%s", db_path);
        char *slash = strrchr(dir, '/');
        const char *base = slash ? slash + 1 : db_path;
        if (slash == dir) {
            snprintf(dir, sizeof dir, "/");
        } else if (slash) {
            *slash = '\0';
        } else {
            snprintf(dir, sizeof dir, ".");
        }
        if (!realpath(dir, rdir) ||
            snprintf(real, sizeof real, "%s/%s", strcmp(rdir, "/") == 0 ? "" : rdir, base) >=
                (int)sizeof real) {
            snprintf(real, sizeof real, "%s", db_path);
        }
    }
    snprintf(path, sizeof path, "%s.lock", real);
    int fd = open(path, O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0) {
        snprintf(msg, msglen, "cannot open the lock file %.512s: %s (%s)", path, strerror(errno),
                 errno == ENOENT ? "the database's directory does not exist: create it, or give "
                                   "another --db"
                                 : "is the database's directory writable?");
        return -1;
    }
    if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
        int e = errno;
        char pid[32] = "";
        ssize_t n = pread(fd, pid, sizeof pid - 1, 0);
        pid[n > 0 ? n : 0] = '\0';
        pid[strcspn(pid, "\n")] = '\0';
        close(fd);
        if (e == EWOULDBLOCK) {
            snprintf(msg, msglen,
                     "the database %.512s is in use by another specl2d%s%s%s; stop it first, or give "
                     "this one another --db",
                     db_path, pid[0] ? " (pid " : "", pid, pid[0] ? ")" : "");
        } else {
            snprintf(msg, msglen, "cannot lock %.512s: %s", path, strerror(e));
        }
        return -1;
    }
    char pid[32];
    int n = snprintf(pid, sizeof pid, "%ld\n", (long)getpid());
    if (ftruncate(fd, 0) != 0 || pwrite(fd, pid, (size_t)n, 0) != n) {
        log_msg(LOG_WARN, "cannot write the pid to %s: %s", path, strerror(errno));
    }
    return 0; /* fd stays open, and locked, until exit */
}

static int
write_port_file(const char *path, int port)
{
    char tmp[4200];
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    FILE *f = fopen(tmp, "w");
    if (!f) {
        return -1;
    }
    fprintf(f, "%d\n", port);
    if (fclose(f) != 0 || rename(tmp, path) != 0) {
        int e = errno;
        unlink(tmp); /* no leftover (ENOSPC, a full quota) */
        errno = e;
        return -1;
    }
    return 0;
}

int
main(int argc, char **argv)
{
    db_log_init(); /* before SQLite is used */
    if (argc >= 2 && strcmp(argv[1], "token") == 0) {
        config_defaults(&g_cfg);
        log_set_level(LOG_WARN);
        return cmd_token(argc, argv);
    }
    config_defaults(&g_cfg);
    static const struct option opts[] = {
        {"db", required_argument, NULL, 'd'},
        {"listen", required_argument, NULL, 'l'},
        {"config", required_argument, NULL, 'c'},
        {"port-file", required_argument, NULL, 'p'},
        {"help", no_argument, NULL, 'h'},
        {"version", no_argument, NULL, 'V'},
        {NULL, 0, NULL, 0},
    };
    char msg[1024];
    /* --help and --version answer whatever else is on the line, even as
     * the value of another option (specl2d --db --version) */
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0) {
            usage(stdout);
            return 0;
        }
        if (strcmp(argv[i], "--version") == 0) {
            printf("specl2d %s\n", SPECL2D_VERSION);
            return 0;
        }
    }
    /* pass 1: the config file, so that options override it */
    int c;
    opterr = 0;
    while ((c = getopt_long(argc, argv, "h", opts, NULL)) != -1) {
        if (c == 'h') { /* before anything it could fail on */
            usage(stdout);
            return 0;
        }
        if (c == 'V') {
            printf("specl2d %s\n", SPECL2D_VERSION);
            return 0;
        }
        if (c == 'c' && config_load_file(&g_cfg, optarg, msg, sizeof msg) != 0) {
            fprintf(stderr, "specl2d: %s\n", msg);
            return 2;
        }
    }
    optind = 1;
    opterr = 1;
    while ((c = getopt_long(argc, argv, "h", opts, NULL)) != -1) {
        switch (c) {
        case 'd':
            if (config_set(&g_cfg, "db", optarg, msg, sizeof msg) != 0) {
                fprintf(stderr, "specl2d: %s\n", msg);
                return 2;
            }
            break;
        case 'l':
            if (config_parse_listen(&g_cfg, optarg, msg, sizeof msg) != 0) {
                fprintf(stderr, "specl2d: %s\n", msg);
                return 2;
            }
            break;
        case 'p':
            if (config_set(&g_cfg, "port_file", optarg, msg, sizeof msg) != 0) {
                fprintf(stderr, "specl2d: %s\n", msg);
                return 2;
            }
            break;
        case 'c': break;
        case 'h': usage(stdout); return 0;
        case 'V': printf("specl2d %s\n", SPECL2D_VERSION); return 0;
        default: usage(stderr); return 2;
        }
    }
    if (optind != argc) {
        fprintf(stderr, "specl2d: unexpected argument '%s'\n", argv[optind]);
        usage(stderr);
        return 2;
    }
    if (g_cfg.max_bodies_bytes <= g_cfg.max_body_bytes) {
        /* a body of max_body_bytes (its buffer one byte more) would get
         * 503 "retry later" forever */
        fprintf(stderr,
                "specl2d: max_bodies_mb = %zu must be more than max_body_bytes = %zu (%.1f MiB): a body "
                "that large could never be received; raise max_bodies_mb to at least %zu or lower "
                "max_body_bytes\n",
                g_cfg.max_bodies_bytes >> 20, g_cfg.max_body_bytes, (double)g_cfg.max_body_bytes / 1048576.0,
                (g_cfg.max_body_bytes >> 20) + 1);
        return 2;
    }
    log_set_level(g_cfg.log_level);
    openblas_set_num_threads(1);
#ifdef __GLIBC__
    /* One malloc arena for all threads. glibc gives each thread that
     * contends for the lock an arena of its own, and an arena keeps the
     * pages of what it freed: the shapes a worker loaded stay resident in
     * its arena after eviction while the next worker fills its own. Measured
     * with cache_mb = 1024, 1,000 shapes and three nearest queries
     * (bench/nearest/run.sh): 2.27 GB resident for 1.07 GB cached, against
     * 1.16 GB with one arena, no slower (38.1 / 41.8 / 167.4 s per query
     * against 44.4 / 46.4 / 165.6 s). Fixing the mmap threshold instead
     * (large blocks mapped and unmapped each time) also kept it at 1.31 GB,
     * but made the same queries 1.4-1.8x slower: page faults are expensive
     * here. The daemon allocates outside its inner loops, so one arena's
     * lock costs nothing measurable. */
    mallopt(M_ARENA_MAX, 1);
#endif
    signal(SIGPIPE, SIG_IGN);
    /* SIGHUP from here on waits for the sigwait below (which logs and
     * ignores it): not a death during the lock, migration or recovery */
    sigset_t hup;
    sigemptyset(&hup);
    sigaddset(&hup, SIGHUP);
    pthread_sigmask(SIG_BLOCK, &hup, NULL);
    /* a file-size limit (ulimit -f, LimitFSIZE=) makes a write fail with
     * EFBIG, which SQLite reports and the storage-trouble path handles,
     * instead of killing the daemon */
    signal(SIGXFSZ, SIG_IGN);

    struct stat dst;
    if (stat(g_cfg.db_path, &dst) == 0 && S_ISDIR(dst.st_mode)) {
        fprintf(stderr, "specl2d: %s is a directory; --db (or db =) names the database file, e.g. %s/specl2.db\n",
                g_cfg.db_path, g_cfg.db_path);
        return 2;
    }
    /* One daemon per database: a second one would put the first one's
     * running work back in the queue (work_recover) and run it again. */
    if (lock_database(g_cfg.db_path, msg, sizeof msg) != 0) {
        fprintf(stderr, "specl2d: %s\n", msg);
        return 1;
    }
    db *d = db_open(g_cfg.db_path, g_cfg.busy_timeout_ms, msg, sizeof msg);
    if (!d) {
        fprintf(stderr, "specl2d: %s\n", msg);
        return 1;
    }
    /* (a read-only database is refused by db_open, before WAL files are made) */
    int version = db_migrate(d, msg, sizeof msg);
    if (version < 0) {
        fprintf(stderr, "specl2d: %s: %s\n", g_cfg.db_path, msg);
        db_close(d);
        return version == -2 ? 2 : 1; /* a newer schema: retrying cannot help */
    }
    db_log_arm(); /* the file opened: damage found from here on is reported */
    work_recover(d);
    db_close(d);

    /* Signals go to the main thread only: block them before any thread starts. */
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    /* SIGHUP's default action ends the process at once (no cleanup, and
     * systemd's Restart=on-failure counts a SIGHUP death as clean, so it
     * would stay down): take it here and keep running */
    sigaddset(&set, SIGHUP);
    pthread_sigmask(SIG_BLOCK, &set, NULL);

    /* connections are file descriptors: take the hard limit, and fit
     * max_connections into it (with room for the database and the logs) */
    struct rlimit rl;
    if (getrlimit(RLIMIT_NOFILE, &rl) == 0) {
        if (rl.rlim_cur < rl.rlim_max) {
            rl.rlim_cur = rl.rlim_max;
            setrlimit(RLIMIT_NOFILE, &rl);
            getrlimit(RLIMIT_NOFILE, &rl);
        }
        if (rl.rlim_cur != RLIM_INFINITY && (rlim_t)g_cfg.max_connections + 256 > rl.rlim_cur) {
            int fit = rl.rlim_cur > 256 + 16 ? (int)(rl.rlim_cur - 256) : 16;
            log_msg(LOG_WARN, "max_connections = %d does not fit the open-file limit %llu: using %d "
                    "(raise the limit, e.g. LimitNOFILE= in the systemd unit)",
                    g_cfg.max_connections, (unsigned long long)rl.rlim_cur, fit);
            g_cfg.max_connections = fit;
        }
    }
    if (pool_start(g_cfg.workers, g_cfg.queue_size, work_background) != 0) {
        fprintf(stderr, "specl2d: cannot start %d worker threads\n", g_cfg.workers);
        return 1;
    }
    if (http_start(msg, sizeof msg) != 0) {
        fprintf(stderr, "specl2d: %s\n", msg);
        pool_stop();
        return 1;
    }
    if (g_cfg.port_file[0] && write_port_file(g_cfg.port_file, http_port()) != 0) {
        /* whoever asked for the file waits for it: fail, do not run unseen
         * (and before 'listening on', which would say the opposite) */
        fprintf(stderr, "specl2d: cannot write the port file %s: %s\n", g_cfg.port_file, strerror(errno));
        http_stop();
        return 1;
    }
    printf("listening on %s:%d\n", g_cfg.listen_addr, http_port());
    fflush(stdout);
    log_msg(LOG_INFO, "specl2d %s: database %s (schema %d), %d HTTP threads, %d workers, k_max %d",
            SPECL2D_VERSION, g_cfg.db_path, version, g_cfg.http_threads, g_cfg.workers,
            g_cfg.k_max);

    int sig = 0;
    while (sigwait(&set, &sig) == 0 && sig == SIGHUP) {
        log_msg(LOG_WARN, "SIGHUP ignored: specl2d does not reload its configuration; restart it "
                          "to apply changes");
    }
    log_msg(LOG_INFO, "signal %d: stopping", sig);
    http_stop(); /* also stops the pool */
    cache_clear();
    if (g_cfg.port_file[0]) {
        unlink(g_cfg.port_file);
    }
    log_msg(LOG_INFO, "stopped");
    return 0;
}
