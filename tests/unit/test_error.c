/* Error struct contract: first error wins, names are stable, clear resets. */
#include <string.h>

#include "sl2/sl2.h"
#include "../../core/src/util.h"
#include "tap.h"

int
main(void)
{
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(err.code == SL2_OK, "cleared error has code OK");
    sl2_status s = SL2_ERR(&err, SL2_EMESH, "face 7", "face %d uses vertex %d but the mesh has %d vertices", 7, 1043, 1000);
    tap_ok(s == SL2_EMESH, "SL2_ERR returns its code");
    tap_str(err.message, "face 7 uses vertex 1043 but the mesh has 1000 vertices", "message formatted");
    tap_str(err.where, "face 7", "where recorded");
    SL2_ERR(&err, SL2_ENOMEM, NULL, "later");
    tap_ok(err.code == SL2_EMESH, "first error wins");
    tap_str(err.message, "face 7 uses vertex 1043 but the mesh has 1000 vertices", "message kept");
    tap_ok(SL2_ERR(NULL, SL2_EIO, NULL, "x") == SL2_EIO, "NULL error struct accepted");
    tap_str(sl2_status_name(SL2_EMESH), "mesh_invalid", "status name");
    tap_str(sl2_status_name(SL2_ELIMIT), "limit_exceeded", "status name limit");
    tap_str(sl2_status_str(SL2_ENOCONV), "eigensolver did not converge", "status text");
    return tap_done();
}
