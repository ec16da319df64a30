/*
 * FNV-1a, 64 bits: the serialized FMU state's check against garbage, truncation and
 * tampering, shared by both flavours' FMI 2.0 bindings (fmi2_native.c and the Python
 * flavour's shim). Not a signature: each flavour checks every field it takes from a state,
 * whatever the check says.
 */
#ifndef FMI2_CHECKSUM_H
#define FMI2_CHECKSUM_H

#include <stddef.h>

#define CHECKSUM_START 1469598103934665603ULL

/* The hash h continued over n more bytes: checksum_more(checksum(a, m), b, n) is the checksum
 * of a and b one after the other. Each byte's step (xor, then a multiplication by an odd
 * number modulo 2^64) is a bijection of h, so two byte strings of one length that differ in a
 * single byte always have different checksums. */
static unsigned long long checksum_more(unsigned long long h, const unsigned char *bytes, size_t n)
{
    size_t k;
    for (k = 0; k < n; ++k) {
        h ^= bytes[k];
        h *= 1099511628211ULL;
    }
    return h;
}

static unsigned long long checksum(const unsigned char *bytes, size_t n)
{
    return checksum_more(CHECKSUM_START, bytes, n);
}

#endif
