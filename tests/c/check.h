/* The C tests' assertion: counts checks and failures, prints the first 30
 * failures with their location, and lets the test go on to report them all. */
#ifndef TURB_TEST_CHECK_H
#define TURB_TEST_CHECK_H

#include <stdio.h>

static int failures = 0, checks = 0;

#define CHECK(cond, ...)                                                  \
    do {                                                                  \
        ++checks;                                                         \
        if (!(cond) && ++failures <= 30) {                                \
            fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__);          \
            fprintf(stderr, __VA_ARGS__);                                 \
            fprintf(stderr, "\n");                                        \
        }                                                                 \
    } while (0)

/* status must be TURB_ERR_INVALID_ARG and the message must name the parameter
 * (needs <string.h>) */
#define CHECK_INVALID(call, name)                                                                  \
    do {                                                                                           \
        turb_status st_ = (call);                                                                  \
        CHECK(st_ == TURB_ERR_INVALID_ARG, "%s: status %d, expected TURB_ERR_INVALID_ARG", #call,  \
              (int)st_);                                                                           \
        CHECK(strstr(turb_last_error(), name) != NULL, "%s: message \"%s\" does not name %s",     \
              #call, turb_last_error(), name);                                                     \
    } while (0)

#endif
