/*
 * FNV-1a, 64 bits: the serialized FMU state's check against garbage, truncation and
 * tampering, shared by both flavours' FMI 2.0 bindings (fmi2_native.c and the Python
 * flavour's shim). Not a signature: each flavour checks every field it takes from a state,
 * whatever the check says.
 */
#ifndef FMI2_CHECKSUM_H
#define FMI2_CHECKSUM_H

#include <stddef.h>

static unsigned long long checksum(const unsigned char *bytes, size_t n)
{
    unsigned long long h = 1469598103934665603ULL;
    size_t k;
    for (k = 0; k < n; ++k) {
        h ^= bytes[k];
        h *= 1099511628211ULL;
    }
    return h;
}

#endif
