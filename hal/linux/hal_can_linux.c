/*
 * Linux target: CAN on SocketCAN. A raw socket bound to one interface,
 * kernel filters for this node's input identifiers, error frames enabled,
 * non-blocking; the receive path drains the socket until it is empty.
 * Frames the kernel drops because the socket's receive queue is full (the
 * main loop fell behind) are counted from SO_RXQ_OVFL's drop count, which
 * each received frame carries, into rx_overruns: lost, never silently.
 */
#include <errno.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include "hal_linux.h"

static int can_fd = -1;
static unsigned long tx_errors;

static char link_name[IFNAMSIZ];
static uint32_t link_ids[8];
static unsigned link_nids;

/* The link (main loop only): down from the receive or send error that says so
 * (ENETDOWN: `ip link set down`; ENODEV: the interface removed) until
 * hal_linux_can_retry finds the interface up and opens a new socket. */
static int link_down, down_pending, down_errno;
static uint32_t link_downs;
/* frames the receive queue dropped: in all, and the socket's count so far */
static uint32_t rx_dropped, drops_seen;

static int is_link_error(int e) { return e == ENETDOWN || e == ENODEV || e == ENXIO; }

/* The link is down: noted once (a send or a receive may see it first). */
static void link_went_down(void)
{
    link_down = 1;
    link_downs++;
}

static int can_write(const hal_can_frame *f)
{
    struct can_frame cf;
    memset(&cf, 0, sizeof cf);
    cf.can_id = f->id & CAN_SFF_MASK;
    cf.can_dlc = f->dlc;
    memcpy(cf.data, f->data, f->dlc);
    if (link_down) return -1; /* counted dropped by the node; retried by the main loop */
    const ssize_t n = write(can_fd, &cf, sizeof cf);
    if (n == (ssize_t)sizeof cf) return 0;
    if (n < 0 && is_link_error(errno)) {
        /* the socket's error goes to whichever call comes first, a send
         * too: the link is down all the same (reported by the next receive) */
        link_went_down();
        down_pending = 1;
        down_errno = errno;
        return -1;
    }
    if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != ENOBUFS) tx_errors++;
    return -1;
}

/* Standard identifiers only (an extended or remote frame never matches). */
static int set_filter(int fd, const uint32_t *ids, unsigned nids)
{
    struct can_filter filt[8];
    for (unsigned i = 0; i < nids && i < 8; i++) {
        filt[i].can_id = ids[i];
        filt[i].can_mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
    }
    return setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, filt, (socklen_t)(nids * sizeof filt[0]));
}

int hal_linux_can_set_filter(const uint32_t *ids, unsigned n)
{
    if (n > 8) return -1;
    if (can_fd >= 0 && set_filter(can_fd, ids, n) < 0) return -1;
    memcpy(link_ids, ids, n * sizeof ids[0]);
    link_nids = n;
    return 0;
}

int hal_linux_can_open(const char *ifname, const uint32_t *ids, unsigned nids, char *err,
                       size_t errlen)
{
    if (strlen(ifname) >= IFNAMSIZ) {
        (void)snprintf(err, errlen, "CAN interface name '%s' is too long", ifname);
        return -1;
    }
    const int fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (fd < 0) {
        (void)snprintf(err, errlen, "cannot open a CAN socket: %s (is the kernel's CAN support "
                                    "loaded? modprobe can-raw)", strerror(errno));
        return -1;
    }
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    (void)snprintf(ifr.ifr_name, sizeof ifr.ifr_name, "%s", ifname); /* fits: checked above */
    if (ioctl(fd, SIOCGIFINDEX, &ifr) < 0) {
        (void)snprintf(err, errlen, "CAN interface '%s' not found (create it: ip link add dev %s "
                                    "type vcan && ip link set up %s)", ifname, ifname, ifname);
        close(fd);
        return -1;
    }
    const int index = ifr.ifr_ifindex;
    if (ioctl(fd, SIOCGIFFLAGS, &ifr) < 0 || !(ifr.ifr_flags & IFF_UP)) {
        (void)snprintf(err, errlen, "CAN interface '%s' is down (ip link set up %s)", ifname, ifname);
        close(fd);
        return -1;
    }
    if (nids > 8) nids = 8;
    const can_err_mask_t errmask = CAN_ERR_MASK;
    const int rcvbuf = 4 * 1024 * 1024;
    if (set_filter(fd, ids, nids) < 0 ||
        setsockopt(fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &errmask, sizeof errmask) < 0) {
        (void)snprintf(err, errlen, "cannot set CAN filters on '%s': %s", ifname, strerror(errno));
        close(fd);
        return -1;
    }
    /* best effort: FORCE goes beyond rmem_max (root / CAP_NET_ADMIN) */
    if (setsockopt(fd, SOL_SOCKET, SO_RCVBUFFORCE, &rcvbuf, sizeof rcvbuf) < 0)
        (void)setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
    const int one = 1;
    if (setsockopt(fd, SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof one) < 0) {
        (void)snprintf(err, errlen, "cannot enable drop counting (SO_RXQ_OVFL) on '%s': %s", ifname,
                       strerror(errno));
        close(fd);
        return -1;
    }
    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = index;
    if (bind(fd, (struct sockaddr *)&addr, sizeof addr) < 0) {
        (void)snprintf(err, errlen, "cannot bind to CAN interface '%s': %s", ifname, strerror(errno));
        close(fd);
        return -1;
    }
    const int fl = fcntl(fd, F_GETFL, 0);
    if (fl < 0 || fcntl(fd, F_SETFL, fl | O_NONBLOCK) < 0) {
        (void)snprintf(err, errlen, "cannot make the CAN socket non-blocking: %s", strerror(errno));
        close(fd);
        return -1;
    }
    can_fd = fd;
    drops_seen = 0; /* a new socket counts from 0 */
    link_down = 0;
    down_pending = 0;
    (void)snprintf(link_name, sizeof link_name, "%s", ifname); /* fits: checked above */
    memcpy(link_ids, ids, nids * sizeof ids[0]);
    link_nids = nids;
    hal_linux_can_set_sender(can_write);
    return fd;
}

/* error frames seen (main loop only) */
static uint32_t bus_errors, bus_off_events;
static uint8_t bus_error, error_passive, bus_off;

/* SO_RXQ_OVFL: the socket's drop count so far (a wrapping uint32), on
 * every frame received; the difference to the last one is what was lost. */
static void count_drops(struct msghdr *msg)
{
    for (struct cmsghdr *c = CMSG_FIRSTHDR(msg); c != NULL; c = CMSG_NXTHDR(msg, c)) {
        if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_RXQ_OVFL &&
            c->cmsg_len >= CMSG_LEN(sizeof(uint32_t))) {
            uint32_t total;
            memcpy(&total, CMSG_DATA(c), sizeof total);
            rx_dropped += total - drops_seen;
            drops_seen = total;
        }
    }
}

int hal_linux_can_recv(hal_can_frame *f, uint32_t *error_class)
{
    struct can_frame cf;
    struct iovec iov = {.iov_base = &cf, .iov_len = sizeof cf};
    union { /* aligned for cmsghdr */
        char buf[CMSG_SPACE(sizeof(uint32_t))];
        struct cmsghdr align;
    } ctrl;
    struct msghdr msg;
    memset(&msg, 0, sizeof msg);
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = ctrl.buf;
    msg.msg_controllen = sizeof ctrl.buf;
    if (down_pending) { /* seen by a send */
        down_pending = 0;
        errno = down_errno;
        return HAL_LINUX_CAN_DOWN;
    }
    if (can_fd < 0 || link_down) return 0;
    const ssize_t n = recvmsg(can_fd, &msg, 0);
    if (n < 0 && is_link_error(errno)) {
        link_went_down();
        return HAL_LINUX_CAN_DOWN;
    }
    if (n < 0) return (errno == EAGAIN || errno == EWOULDBLOCK) ? 0 : -1;
    count_drops(&msg);
    if (n != (ssize_t)sizeof cf) return -1;
    *error_class = 0;
    if (cf.can_id & CAN_ERR_FLAG) {
        *error_class = cf.can_id & CAN_ERR_MASK;
        if (*error_class == 0) *error_class = CAN_ERR_CRTL;
        if ((cf.can_id & CAN_ERR_CRTL) &&
            (cf.data[1] & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)))
            *error_class |= HAL_CAN_ERR_PASSIVE;
        bus_errors++;
        bus_error = 1;
        if (*error_class & CAN_ERR_BUSOFF) { /* the kernel reports each entry once */
            bus_off = 1;
            bus_off_events++;
        }
        if (*error_class & HAL_CAN_ERR_PASSIVE) error_passive = 1;
    }
    f->id = cf.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG) ? 0xFFFFFFFFu : (cf.can_id & CAN_SFF_MASK);
    f->dlc = cf.can_dlc > 8 ? 8 : cf.can_dlc;
    memcpy(f->data, cf.data, f->dlc);
    return 1;
}

unsigned long hal_linux_can_tx_errors(void) { return tx_errors; }

void hal_linux_can_counters(hal_counters *c)
{
    c->bus_errors = bus_errors;
    c->bus_off_events = bus_off_events;
    c->bus_error = bus_error;
    c->error_passive = error_passive;
    c->bus_off = bus_off;
    c->rx_overruns = rx_dropped;
    c->can_down = can_fd < 0 || link_down;
}

int hal_linux_can_link_down(void) { return link_down; }
uint32_t hal_linux_can_link_downs(void) { return link_downs; }
int hal_linux_can_fd(void) { return can_fd; }

int hal_linux_can_retry(void)
{
    if (!link_down) return 1;
    char err[256];
    const int old = can_fd;
    char name[IFNAMSIZ]; /* copies: the open stores its arguments in link_* */
    uint32_t ids[8];
    (void)memcpy(name, link_name, sizeof name);
    (void)memcpy(ids, link_ids, sizeof ids);
    const int fd = hal_linux_can_open(name, ids, link_nids, err, sizeof err);
    if (fd < 0) { return 0; } /* still down (or missing): the old socket stays */
    if (old >= 0) close(old);
    return 1;
}

void hal_linux_can_close(void)
{
    if (can_fd >= 0) close(can_fd);
    can_fd = -1;
    hal_linux_can_set_sender(NULL);
}
