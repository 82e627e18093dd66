/* shellmesh: status code messages (see status.h). */
#include "status.h"

static const char *const sm__status_msgs[] = {
#define SM__STATUS_MSG(name, msg) msg,
    SM_STATUS_LIST(SM__STATUS_MSG)
#undef SM__STATUS_MSG
};

static const char *const sm__status_names[] = {
#define SM__STATUS_NAME(name, msg) #name,
    SM_STATUS_LIST(SM__STATUS_NAME)
#undef SM__STATUS_NAME
};

const char *sm_status_str(sm_status s)
{
    if ((unsigned)s >= SM_STATUS_COUNT)
        return "unknown status";
    return sm__status_msgs[s];
}

const char *sm_status_name(sm_status s)
{
    if ((unsigned)s >= SM_STATUS_COUNT)
        return "SM_UNKNOWN";
    return sm__status_names[s];
}
