/* server/estimate.c: a matrix job's rate, for its time estimate
 * (GET /v1/jobs/{id}: progress.remaining_s). */
#include <math.h>

#include "specl2d.h"

double
job_rate_update(double rate, size_t n, double secs)
{
    if (n == 0) {
        return rate;
    }
    double avg = secs / (double)n;
    if (!(rate >= 0)) {
        return avg;
    }
    /* n pairs at once weigh as n steps of 1/JOB_RATE_PAIRS each */
    double w = 1.0 - pow(1.0 - 1.0 / JOB_RATE_PAIRS, (double)n);
    return rate + w * (avg - rate);
}
