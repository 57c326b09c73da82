/* fail_alloc.cpp — see fail_alloc.h. C++ so that it can replace operator new / delete;
 * the malloc family is wrapped at link time (--wrap), not interposed, so only the test
 * executable's own objects are affected. */
#include "fail_alloc.h"

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <mutex>
#include <new>

extern "C" {
void* __real_malloc(size_t n);
void* __real_calloc(size_t n, size_t size);
void* __real_realloc(void* p, size_t n);
void __real_free(void* p);
void* __real_aligned_alloc(size_t alignment, size_t n);
int __real_posix_memalign(void** out, size_t alignment, size_t n);
}

namespace {

std::atomic<long> countdown{0}; /* > 0: allocations left until the failing one */
std::atomic<int> injected{0};
std::atomic<long> seen{0};

bool fail_now()
{
    seen.fetch_add(1, std::memory_order_relaxed);
    if (countdown.load(std::memory_order_relaxed) <= 0) return false;
    if (countdown.fetch_sub(1) != 1) return false;
    injected.store(1);
    return true;
}

/* The tracked blocks: an open-addressing set of addresses (linear probing, deletion by
 * backward shift), with each block's size for the report. */
constexpr size_t kSlots = size_t(1) << 17; /* up to 65536 live blocks tracked */
struct Slot {
    uintptr_t address;
    size_t size;
};
Slot* slots; /* __real_calloc'ed at the first track_begin */
size_t live;
bool tracking;
std::mutex lock;

size_t slot_of(uintptr_t a) { return (size_t)((a >> 4) * 0x9E3779B97F4A7C15ull >> 47) & (kSlots - 1); }

void track(void* p, size_t size)
{
    if (!p) return;
    std::lock_guard<std::mutex> g(lock);
    if (!tracking || live >= kSlots / 2) return;
    size_t i = slot_of((uintptr_t)p);
    while (slots[i].address) i = (i + 1) & (kSlots - 1);
    slots[i] = {(uintptr_t)p, size};
    live++;
}

void untrack(void* p)
{
    if (!p) return;
    std::lock_guard<std::mutex> g(lock);
    if (!tracking) return;
    size_t i = slot_of((uintptr_t)p);
    while (slots[i].address && slots[i].address != (uintptr_t)p) i = (i + 1) & (kSlots - 1);
    if (!slots[i].address) return; /* allocated before tracking began */
    /* backward-shift deletion keeps every other entry reachable from its home slot */
    size_t hole = i, j = i;
    for (;;) {
        j = (j + 1) & (kSlots - 1);
        if (!slots[j].address) break;
        size_t home = slot_of(slots[j].address);
        bool movable = hole <= j ? (home <= hole || home > j) : (home <= hole && home > j);
        if (movable) slots[hole] = slots[j], hole = j;
    }
    slots[hole] = {0, 0};
    live--;
}

void* new_impl(size_t n, bool nothrow)
{
    void* p = fail_now() ? nullptr : __real_malloc(n ? n : 1);
    if (!p) {
        if (nothrow) return nullptr;
        throw std::bad_alloc();
    }
    track(p, n);
    return p;
}

void delete_impl(void* p)
{
    untrack(p);
    __real_free(p);
}

} // namespace

extern "C" {

void* __wrap_malloc(size_t n)
{
    void* p = fail_now() ? nullptr : __real_malloc(n);
    track(p, n);
    return p;
}

void* __wrap_calloc(size_t n, size_t size)
{
    void* p = fail_now() ? nullptr : __real_calloc(n, size);
    track(p, n * size);
    return p;
}

void* __wrap_realloc(void* p, size_t n)
{
    if (p && n == 0) { /* glibc frees and returns NULL */
        untrack(p);
        return __real_realloc(p, 0);
    }
    if (fail_now()) return nullptr; /* p stays valid, as a real failure leaves it */
    void* q = __real_realloc(p, n);
    if (q) untrack(p), track(q, n);
    return q;
}

void __wrap_free(void* p)
{
    untrack(p);
    __real_free(p);
}

void* __wrap_aligned_alloc(size_t alignment, size_t n)
{
    void* p = fail_now() ? nullptr : __real_aligned_alloc(alignment, n);
    track(p, n);
    return p;
}

int __wrap_posix_memalign(void** out, size_t alignment, size_t n)
{
    if (fail_now()) return 12; /* ENOMEM */
    int rc = __real_posix_memalign(out, alignment, n);
    if (rc == 0) track(*out, n);
    return rc;
}

void fail_alloc_arm(long n)
{
    injected.store(0);
    countdown.store(n);
}

void fail_alloc_disarm(void) { countdown.store(0); }

int fail_alloc_injected(void) { return injected.load(); }

long fail_alloc_count(void) { return seen.load(); }

void fail_alloc_track_begin(void)
{
    std::lock_guard<std::mutex> g(lock);
    if (!slots) slots = static_cast<Slot*>(__real_calloc(kSlots, sizeof(Slot)));
    if (live)
        for (size_t i = 0; slots && i < kSlots; ++i) slots[i] = {0, 0};
    live = 0;
    tracking = slots != nullptr;
}

long fail_alloc_track_end(size_t* first_size)
{
    std::lock_guard<std::mutex> g(lock);
    tracking = false;
    if (first_size) {
        *first_size = 0;
        for (size_t i = 0; slots && i < kSlots; ++i)
            if (slots[i].address) {
                *first_size = slots[i].size;
                break;
            }
    }
    return (long)live;
}

} // extern "C"

/* The replaceable global allocation functions (all the unaligned ones, so that ASan never
 * sees a block from this operator new freed by its own operator delete, or the reverse). */
void* operator new(size_t n) { return new_impl(n, false); }
void* operator new[](size_t n) { return new_impl(n, false); }
void* operator new(size_t n, const std::nothrow_t&) noexcept { return new_impl(n, true); }
void* operator new[](size_t n, const std::nothrow_t&) noexcept { return new_impl(n, true); }
void operator delete(void* p) noexcept { delete_impl(p); }
void operator delete[](void* p) noexcept { delete_impl(p); }
void operator delete(void* p, size_t) noexcept { delete_impl(p); }
void operator delete[](void* p, size_t) noexcept { delete_impl(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { delete_impl(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { delete_impl(p); }
