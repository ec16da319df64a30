/* Symbols of the native FMUs that stay inside the binary: two FMUs in one
 * process must not interpose each other's functions; only the fmi2 functions
 * are exported (FMI2_Export). */
#ifndef INTERNAL_H
#define INTERNAL_H

#ifndef INTERNAL           /* a test that calls them builds with -DINTERNAL= */
#if defined(__GNUC__) && !defined(_WIN32)
#define INTERNAL __attribute__((visibility("hidden")))
#else
#define INTERNAL
#endif
#endif

#endif
