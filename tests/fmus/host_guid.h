/* For the test hosts: the GUID of an extracted FMU, read from its modelDescription.xml as a host does
 * (the folder above the resources folder given as a file: URI). Returns a static buffer ("" if not found). */
#ifndef HOST_GUID_H
#define HOST_GUID_H
#include <stdio.h>
#include <string.h>

static const char *host_guid(const char *resource_uri)
{
    static char guid[256];
    char path[4096];
    const char *p = strncmp(resource_uri, "file://", 7) == 0 ? resource_uri + 7 : resource_uri;
    snprintf(path, sizeof path, "%s", p);
    size_t n = strlen(path);
    while (n > 0 && path[n - 1] == '/') path[--n] = 0;
    char *slash = strrchr(path, '/');
    if (slash) *slash = 0;
    strncat(path, "/modelDescription.xml", sizeof path - strlen(path) - 1);
    guid[0] = 0;
    FILE *f = fopen(path, "rb");
    if (!f) return guid;
    static char text[65536];
    size_t k = fread(text, 1, sizeof text - 1, f);
    fclose(f);
    text[k] = 0;
    const char *g = strstr(text, " guid=\"");
    if (g) {
        g += 7;
        const char *e = strchr(g, '"');
        if (e && (size_t)(e - g) < sizeof guid) {
            memcpy(guid, g, (size_t)(e - g));
            guid[e - g] = 0;
        }
    }
    return guid;
}
#endif
