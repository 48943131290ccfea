/* server/tokens.c: API tokens.
 *
 * A token is "sl2_<16 hex id>_<64 hex secret>" (32 random bytes of
 * secret from OpenSSL's RAND_bytes). The database keeps the id, the scope
 * and SHA-256 of the whole token text, never the token itself. Checking a
 * token finds the row by its id and compares the hash with CRYPTO_memcmp,
 * whose time does not depend on where the bytes differ.
 *
 * Scopes are ordered: admin > write > read.
 */
#include <stdio.h>
#include <string.h>
#include <time.h>

#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/rand.h>

#include "specl2d.h"

#define ID_HEX 16
#define SECRET_BYTES 32

static const char *const scope_names[] = {"none", "read", "write", "admin"};

int
scope_parse(const char *s)
{
    for (int i = SCOPE_READ; i <= SCOPE_ADMIN; i++) {
        if (strcmp(s, scope_names[i]) == 0) {
            return i;
        }
    }
    return -1;
}

const char *
scope_name(int scope)
{
    return (scope >= 0 && scope <= SCOPE_ADMIN) ? scope_names[scope] : "none";
}

static void
hex(const unsigned char *in, size_t n, char *out)
{
    static const char digits[] = "0123456789abcdef";
    for (size_t i = 0; i < n; i++) {
        out[2 * i] = digits[in[i] >> 4];
        out[2 * i + 1] = digits[in[i] & 15];
    }
    out[2 * n] = '\0';
}

static int
sha256(const void *data, size_t len, unsigned char out[32])
{
    unsigned int olen = 0;
    return EVP_Digest(data, len, out, &olen, EVP_sha256(), NULL) == 1 && olen == 32 ? 0 : -1;
}

int
tokens_create(db *d, int scope, char *out, size_t outlen, char *msg, size_t msglen)
{
    unsigned char idb[ID_HEX / 2], secret[SECRET_BYTES], h[32];
    char idhex[ID_HEX + 1], sechex[2 * SECRET_BYTES + 1];
    if (outlen < 4 + ID_HEX + 1 + 2 * SECRET_BYTES + 1) {
        snprintf(msg, msglen, "token buffer too small");
        return -1;
    }
    if (RAND_bytes(idb, sizeof idb) != 1 || RAND_bytes(secret, sizeof secret) != 1) {
        snprintf(msg, msglen, "the system random generator failed (OpenSSL RAND_bytes)");
        return -1;
    }
    hex(idb, sizeof idb, idhex);
    hex(secret, sizeof secret, sechex);
    snprintf(out, outlen, "sl2_%s_%s", idhex, sechex);
    if (sha256(out, strlen(out), h) != 0) {
        snprintf(msg, msglen, "SHA-256 failed (OpenSSL EVP)");
        return -1;
    }
    sqlite3_stmt *st = db_stmt(d, "INSERT INTO tokens (id, hash, scope, created) VALUES (?, ?, ?, ?)");
    if (!st) {
        snprintf(msg, msglen, "cannot prepare token insert: %s", db_errmsg(d));
        return -1;
    }
    sqlite3_bind_text(st, 1, idhex, -1, SQLITE_TRANSIENT);
    sqlite3_bind_blob(st, 2, h, sizeof h, SQLITE_TRANSIENT);
    sqlite3_bind_text(st, 3, scope_name(scope), -1, SQLITE_STATIC);
    sqlite3_bind_double(st, 4, wall_s());
    int rc = sqlite3_step(st);
    sqlite3_reset(st);
    if (rc != SQLITE_DONE) {
        snprintf(msg, msglen, "cannot store the token: %s", db_errmsg(d));
        return -1;
    }
    OPENSSL_cleanse(secret, sizeof secret);
    return 0;
}

bool
tokens_any(db *d)
{
    sqlite3_stmt *st = db_stmt(d, "SELECT EXISTS (SELECT 1 FROM tokens)");
    if (!st) {
        return true; /* fail closed */
    }
    bool any = true;
    if (sqlite3_step(st) == SQLITE_ROW) {
        any = sqlite3_column_int(st, 0) != 0;
    }
    sqlite3_reset(st);
    return any;
}

int
tokens_check(db *d, const char *token)
{
    size_t len = strlen(token);
    if (len != 4 + ID_HEX + 1 + 2 * SECRET_BYTES || strncmp(token, "sl2_", 4) != 0 ||
        token[4 + ID_HEX] != '_') {
        return SCOPE_NONE;
    }
    char idhex[ID_HEX + 1];
    memcpy(idhex, token + 4, ID_HEX);
    idhex[ID_HEX] = '\0';
    unsigned char h[32];
    if (sha256(token, len, h) != 0) {
        return SCOPE_NONE;
    }
    sqlite3_stmt *st = db_stmt(d, "SELECT hash, scope FROM tokens WHERE id = ?");
    if (!st) {
        return SCOPE_NONE;
    }
    sqlite3_bind_text(st, 1, idhex, -1, SQLITE_TRANSIENT);
    int scope = SCOPE_NONE;
    if (sqlite3_step(st) == SQLITE_ROW) {
        const void *stored = sqlite3_column_blob(st, 0);
        int n = sqlite3_column_bytes(st, 0);
        const char *sc = (const char *)sqlite3_column_text(st, 1);
        if (stored && n == 32 && CRYPTO_memcmp(stored, h, 32) == 0 && sc) {
            int s = scope_parse(sc);
            scope = s < 0 ? SCOPE_NONE : s;
        }
    }
    sqlite3_reset(st);
    return scope;
}

int
tokens_list(db *d, FILE *out, char *msg, size_t msglen)
{
    sqlite3_stmt *st = db_stmt(d, "SELECT id, scope, created FROM tokens ORDER BY created, id");
    if (!st) {
        snprintf(msg, msglen, "cannot read the tokens: %s", db_errmsg(d));
        return -1;
    }
    int n = 0;
    while (sqlite3_step(st) == SQLITE_ROW) {
        time_t t = (time_t)sqlite3_column_double(st, 2);
        struct tm tm;
        char when[32] = "?";
        if (gmtime_r(&t, &tm)) {
            strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", &tm);
        }
        fprintf(out, "%s\t%s\t%s\n", (const char *)sqlite3_column_text(st, 0),
                (const char *)sqlite3_column_text(st, 1), when);
        n++;
    }
    sqlite3_reset(st);
    return n;
}

int
tokens_revoke(db *d, const char *which, char *msg, size_t msglen)
{
    /* the id (16 hex digits), or the whole token, whose id it holds */
    char idhex[ID_HEX + 1];
    size_t len = strlen(which);
    if (len == 4 + ID_HEX + 1 + 2 * SECRET_BYTES && strncmp(which, "sl2_", 4) == 0) {
        memcpy(idhex, which + 4, ID_HEX);
    } else if (len == ID_HEX) {
        memcpy(idhex, which, ID_HEX);
    } else {
        snprintf(msg, msglen,
                 "'%.80s' is neither a token id (16 hex digits, as `specl2d token list` prints) nor a token",
                 which);
        return 1;
    }
    idhex[ID_HEX] = '\0';
    sqlite3_stmt *st = db_stmt(d, "DELETE FROM tokens WHERE id = ?");
    if (!st) {
        snprintf(msg, msglen, "cannot delete the token: %s", db_errmsg(d));
        return -1;
    }
    sqlite3_bind_text(st, 1, idhex, -1, SQLITE_TRANSIENT);
    int rc = sqlite3_step(st);
    int changed = sqlite3_changes(db_sqlite(d));
    sqlite3_reset(st);
    if (rc != SQLITE_DONE) {
        snprintf(msg, msglen, "cannot delete the token: %s", db_errmsg(d));
        return -1;
    }
    if (changed == 0) {
        snprintf(msg, msglen, "no token with id %s (`specl2d token list` prints the ids)", idhex);
        return 1;
    }
    return 0;
}
